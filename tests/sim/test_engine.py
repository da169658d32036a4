"""The engine in-process: firmware reactions, sensors, clocks."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usmdrive import params
from usmdrive.protocol import Interpreter
from usmdrive.sim import ClockKind, Engine


def _drive(p=None):
    engine = Engine(p or params.load())
    return engine, Interpreter(engine.firmware)


def _q(interp: Interpreter, line: str) -> str:
    return interp.feed(line.encode() + b"\n").decode().strip()


def test_overcurrent_trips_the_bridges_and_raises_101() -> None:
    p = params.load()
    low = dataclasses.replace(p, firmware=dataclasses.replace(p.firmware, trip_current_a=0.05))
    engine, interp = _drive(low)
    interp.feed(b"OUTP ON\nSYST:STEP 0.2\n")
    assert _q(interp, "OUTP?") == "0"
    assert _q(interp, "SYST:ERR?") == '101,"Overcurrent trip"'
    assert engine.firmware.sequencer.level == 0.0
    assert int(_q(interp, "*ESR?")) & 8  # device-dependent error bit


def test_sensor_that_stops_answering_raises_102_and_keeps_last_reading() -> None:
    engine, interp = _drive()
    interp.feed(b"OUTP ON\nSYST:STEP 0.3\n")
    good = float(_q(interp, "MEAS:CURR? STAT"))
    assert good > 0
    engine.i2c.detach(engine.params.power.sensor.stator_address)
    interp.feed(b"SYST:STEP 0.05\n")
    assert _q(interp, "SYST:ERR?") == '102,"Current sensor not answering"'
    assert float(_q(interp, "MEAS:CURR? STAT")) == good
    assert _q(interp, "SYST:ERR?") == '0,"No error"'  # raised once per outage


def test_stalled_rotor_raises_104_once() -> None:
    _, interp = _drive()
    interp.feed(b"LOAD:TORQ 2\nOUTP ON\nSYST:STEP 1\n")
    assert float(_q(interp, "MEAS:SPE?")) == 0.0
    assert _q(interp, "SYST:ERR?") == '104,"Rotor stalled"'
    interp.feed(b"SYST:STEP 1\n")
    assert _q(interp, "SYST:ERR?") == '0,"No error"'


def test_sensor_reads_the_supply_current_through_i2c() -> None:
    engine, interp = _drive()
    interp.feed(b"OUTP ON\nSYST:STEP 0.5\n")
    true_stator = engine._chain_readings.supply_currents[0]
    measured = float(_q(interp, "MEAS:CURR? STAT"))
    lsb = engine.firmware.sensors.current_lsb_a
    assert measured == pytest.approx(true_stator, abs=max(0.02 * true_stator, 5 * lsb))
    # the idle rotor bridges draw nothing: the reading is the sensor's own noise (one
    # sample, no averaging in the shipped configuration), within four of its sigma
    sensor = engine.params.power.sensor
    noise_a = sensor.noise_shunt_v / sensor.shunt_resistance_ohm
    assert engine._chain_readings.supply_currents[1] == 0.0
    assert float(_q(interp, "MEAS:CURR? ROT")) == pytest.approx(0.0, abs=4 * noise_a + lsb)


def test_supply_off_gives_no_drive_voltage_and_on_again_starts() -> None:
    engine, interp = _drive()
    interp.feed(b"SYST:POW OFF\nOUTP ON\nSYST:STEP 0.3\n")
    assert _q(interp, "OUTP?") == "1"
    assert abs(engine._drive.va) < 1.0  # no supply: only what the idle network leaks
    assert float(_q(interp, "MEAS:SPE?")) == 0.0
    interp.feed(b"SYST:POW ON\nSYST:STEP 0.3\n")
    assert abs(engine._drive.va) == pytest.approx(150.0, rel=0.03)
    assert float(_q(interp, "MEAS:SPE?")) > 0


def test_rst_puts_the_motor_at_rest_and_time_at_zero() -> None:
    engine, interp = _drive()
    interp.feed(b"OUTP ON\nSYST:STEP 0.3\n*RST\n")
    assert float(_q(interp, "SYST:TIME?")) == 0.0
    assert float(_q(interp, "MEAS:SPE?")) == 0.0
    assert engine.motor.x.any() is False or not engine.motor.x.any()


def test_real_clock_counts_overruns_instead_of_absorbing_them() -> None:
    wall = [0.0]
    p = params.load()
    engine = Engine(p, ClockKind.REAL, wall=lambda: wall[0])
    wall[0] = 0.0105  # ten periods and a half later
    engine.run_due(budget_s=1.0)
    assert engine.ticks == 10
    assert engine.overruns() == 9  # all but the last were found more than a period late
    wall[0] = 0.0115
    engine.run_due(budget_s=1.0)
    assert engine.ticks == 11 and engine.overruns() == 9


def test_switch_exact_fidelity_agrees_with_the_envelope() -> None:
    from usmdrive.sim import Fidelity

    readings = {}
    for fidelity in (Fidelity.ENVELOPE, Fidelity.SWITCH):
        engine = Engine(params.load(), fidelity=fidelity)
        interp = Interpreter(engine.firmware)
        interp.feed(b"LOAD:TORQ 0.2\nOUTP ON\nSYST:STEP 0.4\n")
        speed = float(_q(interp, "MEAS:SPE?"))
        amplitude = abs(engine._drive.va)
        current = engine._chain_readings.supply_currents[0]
        readings[fidelity] = (speed, amplitude, current)
    env, sw = readings[Fidelity.ENVELOPE], readings[Fidelity.SWITCH]
    assert sw[0] == pytest.approx(env[0], rel=0.03)
    assert sw[1] == pytest.approx(env[1], rel=0.01)
    assert sw[2] == pytest.approx(env[2], rel=0.03)


def test_losses_heat_the_motor_and_the_resonance_drifts_away() -> None:
    engine, interp = _drive()
    interp.feed(b"LOAD:TORQ 0.2\nOUTP ON\nSYST:STEP 2\n")
    cold = float(_q(interp, "MEAS:SPE?"))
    assert float(_q(interp, "MEAS:TEMP? STAT")) < 26.0
    for _ in range(5):
        interp.feed(b"SYST:STEP 60\n")
    hot_stator = float(_q(interp, "MEAS:TEMP? STAT"))
    hot_rotor = float(_q(interp, "MEAS:TEMP? ROT"))
    warm = float(_q(interp, "MEAS:SPE?"))
    assert hot_stator > 35.0 and hot_rotor > 27.0
    drift = engine.params.thermal.resonance_drift_hz_per_k
    expected = engine.params.plant.stator.resonance_hz + drift * (hot_stator - 25.0)
    assert engine.motor.stator.k == pytest.approx(
        engine.motor.stator.m * (2 * 3.141592653589793 * expected) ** 2, rel=1e-3)
    assert warm < 0.93 * cold  # a fixed-frequency drive loses speed as the motor warms


@pytest.mark.parametrize("mode", ["STAT", "DUAL", "ROT", "DIFF"])
def test_soft_start_follows_the_ramp(mode: str) -> None:
    # At a few per cent of amplitude the pulses are narrower than the dead time, where
    # the fundamental hardly follows the width; a proportional feed-forward once jumped to
    # full width there and put 227 V on one group at 5 % of the ramp. Later the ramp
    # steps scaled from a narrow anchor ran up to 10 V above it, and narrow pulses came
    # out at a fifth of their target or twice it. Measured now: at most 0.58 V above the
    # ramp and 0.64 V below it.
    from usmdrive.modes import Mode

    engine, interp = _drive()
    interp.feed(f"MODE {mode}\nOUTP ON\n".encode())
    m = Mode(mode)
    driven = [m.drives_stator] * 2 + [m.drives_rotor] * 2
    above = below = 0.0
    for _ in range(110):
        interp.feed(b"SYST:STEP 0.001\n")
        ramp = 150.0 * engine.firmware.sequencer.level
        volts = [abs(v) for v, on in zip(engine.piezo_voltages, driven, strict=True) if on]
        above = max(above, max(volts) - ramp)
        below = max(below, ramp - min(volts))
    assert above < 1.0, f"{above:.2f} V above the ramp"
    assert below < 1.5, f"{below:.2f} V below the ramp"


def test_hard_stop_in_dual_rings_down_and_stays_down() -> None:
    # After OUTP OFF with no ramp the waves ring down from both vibrators at random
    # relative phase; the contact's power shares are ill-conditioned there, and the
    # negative damping they gave once pumped the rotor's modes up to 7 um and ran the
    # rotor backwards (then the model overflowed: device error 100).
    engine, interp = _drive()
    interp.feed(b"MODE DUAL;:OUTP ON;:SYST:STEP 0.4;:OUTP:RAMP 0;:OUTP OFF\n")
    running = np.abs(engine.motor.x[:8]).max()
    peak, slowest = 0.0, 0.0
    for _ in range(300):
        engine.step(0.001)
        peak = max(peak, float(np.abs(engine.motor.x[:8]).max()))
        slowest = min(slowest, float(engine.motor.x[8]))
    assert peak <= running
    assert slowest >= 0.0
    assert _q(interp, "SYST:ERR?") == '0,"No error"'
    assert float(_q(interp, "MEAS:SPE?")) == 0.0


def test_a_retune_during_a_mode_change_does_not_overshoot() -> None:
    # Found by the live state machine: STAT running, then MODE ROT with a new FREQ. The
    # ramp-down's registers were scaled from an anchor taken at the old frequency while
    # the motor's load moved to the new detuning: 191 V on A and 37 rpm, above the
    # no-load speed.
    engine, interp = _drive()
    interp.feed(b"OUTP ON\nSYST:STEP 0.103475\n")
    before = float(_q(interp, "MEAS:SPE?"))
    interp.feed(b"MODE ROT;:FREQ 47654.0;:OUTP ON\n")
    peak_v, peak_rpm = 0.0, 0.0
    for _ in range(200):
        interp.feed(b"SYST:STEP 0.001\n")
        peak_v = max(peak_v, abs(engine._drive.va), abs(engine._drive.vap))
        peak_rpm = max(peak_rpm, float(_q(interp, "MEAS:SPE?")))
    assert peak_v <= 1.03 * 150.0
    assert peak_rpm <= 1.01 * before


def _running_on_the_flank() -> tuple[Engine, Interpreter]:
    # 0.2 N*m, 200 Hz above resonance: where the speed tracker holds 23 rpm
    engine, interp = _drive()
    interp.feed(b"LOAD:TORQ 0.2\nFREQ 47700\nOUTP ON\nSYST:STEP 3\n")
    return engine, interp


def test_piezo_amplitude_is_held_while_the_motor_warms() -> None:
    # As the stator warms its resonance falls and the motor draws less current: at fixed
    # registers the piezo voltage rose by 1.2 % before the feed-forward was redone, then
    # jumped back (1.5 % of speed); 71 % of the ticks were more than 0.3 % off. The
    # amplitude loop holds it within about a count (0.26 % here). What is left are
    # single ticks of the chain's coupling to the plant ringing after a solve (0.5 %).
    engine, interp = _running_on_the_flank()
    target = 0.5 * engine.firmware.settings.voltage_vpp
    errors: list[float] = []
    engine.observers.append(
        lambda e: errors.append(max(abs(e._drive.va), abs(e._drive.vb)) / target - 1.0))
    cold = float(_q(interp, "MEAS:TEMP?"))
    interp.feed(b"SYST:STEP 60\n")
    assert float(_q(interp, "MEAS:TEMP?")) - cold > 3.0  # the load did drift
    off = [e for e in errors if abs(e) > 0.003]
    assert len(off) < 0.01 * len(errors)
    assert max(abs(e) for e in errors) < 0.006


def test_a_frequency_step_runs_single_periods_and_settles_on_the_target() -> None:
    # A long first tick after FREQ ran the chain on the load of the old frequency for up
    # to 100 ms; the feed-forward is redone once, not on a current still settling.
    engine, interp = _running_on_the_flank()
    produced = float(_q(interp, "FREQ?"))
    counts = round(engine.params.power.pwm.clock_hz / produced)
    feed_forwards = []
    original = engine.chain.feed_forward

    def counted(*args, **kwargs):
        feed_forwards.append(engine.time_s)
        return original(*args, **kwargs)

    engine.chain.feed_forward = counted  # type: ignore[method-assign]
    spans: list[tuple[int, float]] = []
    engine.observers.append(lambda e: spans.append((e.ticks, abs(e._drive.va))))
    start = engine.ticks
    interp.feed(f"FREQ {engine.params.power.pwm.clock_hz / (counts + 1)!r}\n".encode())
    interp.feed(b"SYST:STEP 0.1\n")
    assert spans[0][0] == start + 1
    settled = [v for ticks, v in spans if ticks - start >= 30]
    assert settled and all(abs(v / 150.0 - 1.0) < 0.005 for v in settled)
    assert len(feed_forwards) == 1
