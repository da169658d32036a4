"""Every fault through the Python API on an Engine (virtual clock): reaction, clear, recovery."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive import params
from usmdrive.faults import (
    BridgeShort,
    FaultConflictError,
    FaultKind,
    Group,
    GroupOpen,
    I2cStuck,
    ResonanceJump,
    RotorJam,
    SensorFrozen,
    SensorNack,
    SupplySag,
)
from usmdrive.faults.reaction import RUNNING, reaction_figures, reaction_time, time_until
from usmdrive.firmware_model.errors import DeviceError
from usmdrive.protocol import Interpreter, Vibrator
from usmdrive.sim import Engine, Fidelity

P = params.load()
PERIOD = P.firmware.control_period_s


def _running(p=P, commands: bytes = RUNNING) -> tuple[Engine, Interpreter]:
    engine = Engine(p)
    interp = Interpreter(engine.firmware)
    interp.feed(commands)
    return engine, interp


def _q(interp: Interpreter, line: str) -> str:
    return interp.feed(line.encode() + b"\n").decode().strip()


def _errors(interp: Interpreter) -> list[int]:
    text = _q(interp, "SYST:ERR:ALL?")
    codes = [int(c) for c in text.split(",")[::2]]
    return [c for c in codes if c != 0]


def test_api_inject_list_clear() -> None:
    engine, _ = _running()
    faults = engine.faults
    faults.inject(SensorNack(Vibrator.STAT))
    faults.inject(SupplySag(10.0))
    faults.inject(SupplySag(9.5))  # same kind and target: replaces
    faults.inject(SensorNack(Vibrator.ROT))
    assert faults.active() == (SensorNack(Vibrator.STAT), SupplySag(9.5), SensorNack(Vibrator.ROT))
    assert faults.injected_at(SupplySag(9.5)) == pytest.approx(0.3)
    assert faults.clear(FaultKind.SENSOR_NACK, Vibrator.ROT) == 1
    assert faults.clear(FaultKind.ROTOR_JAM) == 0
    assert faults.clear(FaultKind.SENSOR_NACK) == 1
    assert faults.active() == (SupplySag(9.5),)
    assert faults.clear_all() == 1
    assert faults.active() == ()


def test_sensor_nack_raises_102_within_one_poll_and_recovers() -> None:
    engine, interp = _running()
    good = float(_q(interp, "MEAS:CURR? STAT"))
    t = reaction_time(engine, SensorNack(Vibrator.STAT), DeviceError.SENSOR_NACK)
    # polled every 2.5 ms, in 1 ms periods: the next poll is at most 3 periods away
    assert PERIOD <= t <= 3 * PERIOD + 1e-9
    interp.feed(b"SYST:STEP 0.1\n")
    assert _errors(interp) == [102]  # once per outage
    assert float(_q(interp, "MEAS:CURR? STAT")) == good  # the last good reading is kept
    assert engine.firmware.sensors.answering == [False, True]
    engine.faults.clear(FaultKind.SENSOR_NACK)
    interp.feed(b"SYST:STEP 0.05\n")
    assert engine.firmware.sensors.answering == [True, True]
    assert float(_q(interp, "MEAS:CURR? STAT")) != good  # live readings again
    assert _errors(interp) == []


def test_stuck_bus_runs_recovery_then_reports_both_sensors() -> None:
    engine, interp = _running()
    poller = engine.firmware.sensors
    before = poller.recoveries
    t = reaction_time(engine, I2cStuck(), DeviceError.SENSOR_NACK)
    assert t <= 3 * PERIOD + 1e-9
    assert engine.firmware.pending_errors()[-2:] == (102, 102)
    attempts = P.firmware.i2c_recovery_attempts
    assert poller.recoveries - before == attempts  # one poll so far, every attempt tried
    for _ in range(30):
        engine.step(PERIOD)  # single periods: a poll every third
    assert _errors(interp) == [102, 102]
    polls = (poller.recoveries - before) // attempts
    assert polls == 11  # it keeps trying at every poll
    engine.faults.clear_all()
    interp.feed(b"SYST:STEP 0.01\n")
    assert poller.answering == [True, True]
    stuck_recoveries = poller.recoveries
    interp.feed(b"SYST:STEP 0.05\n")
    assert poller.recoveries == stuck_recoveries  # a free bus needs none
    assert _errors(interp) == []


def test_frozen_sensor_is_detected_while_the_output_runs() -> None:
    engine, interp = _running()
    frozen_value = float(_q(interp, "MEAS:CURR? STAT"))
    t = reaction_time(engine, SensorFrozen(Vibrator.STAT), DeviceError.SENSOR_FROZEN)
    polls = P.firmware.sensor_frozen_polls
    # polls come every 3 periods; the first frozen reading may be the one before injection
    assert (polls - 2) * 3 * PERIOD <= t <= polls * 3 * PERIOD + 1e-9
    assert _errors(interp) == [105]
    interp.feed(b"FREQ 47800;:SYST:STEP 0.2\n")  # the drive changes, the reading does not
    assert float(_q(interp, "MEAS:CURR? STAT")) == pytest.approx(frozen_value, abs=0.05)
    assert _errors(interp) == []  # once per outage
    engine.faults.clear(FaultKind.SENSOR_FROZEN)
    interp.feed(b"SYST:STEP 0.05\n")
    assert engine.firmware.sensors.frozen == [False, False]


def test_frozen_sensor_is_detected_in_a_long_virtual_step() -> None:
    engine, interp = _running()
    engine.faults.inject(SensorFrozen(Vibrator.ROT))
    interp.feed(b"SYST:STEP 0.5\n")
    assert _errors(interp) == [105]


def test_live_sensors_are_never_judged_frozen() -> None:
    _, interp = _running()
    interp.feed(b"SYST:STEP 3\n")  # about 1000 polls of each sensor, most in long ticks
    assert _errors(interp) == []


def test_bridge_short_trips_101_in_two_periods_and_again_until_cleared() -> None:
    engine, interp = _running()
    t = reaction_time(engine, BridgeShort(Group.A), DeviceError.OVERCURRENT)
    assert t <= 2 * PERIOD + 1e-9
    assert _q(interp, "OUTP?") == "0"
    assert engine.firmware.sequencer.level == 0.0
    assert _errors(interp) == [101]
    interp.feed(b"OUTP ON;:SYST:STEP 0.01\n")  # re-armed: the short trips it again
    assert _errors(interp) == [101]
    assert _q(interp, "OUTP?") == "0"
    engine.faults.clear(FaultKind.BRIDGE_SHORT)
    interp.feed(b"OUTP ON;:SYST:STEP 0.3\n")
    assert _q(interp, "OUTP?") == "1"
    assert float(_q(interp, "MEAS:SPE?")) > 20.0
    assert _errors(interp) == []


def test_short_on_an_idle_channel_flows_only_when_it_is_driven() -> None:
    engine, interp = _running()  # STAT: the rotor's bridges idle
    engine.faults.inject(BridgeShort(Group.BP))
    interp.feed(b"SYST:STEP 0.1\n")
    assert _errors(interp) == []
    interp.feed(b"MODE DUAL;:SYST:STEP 0.3\n")
    assert _errors(interp) == [101]
    interp.feed(b"SYST:STEP 0.3\n")  # after the trip the modes ring down cleanly
    assert _errors(interp) == []
    assert float(_q(interp, "MEAS:SPE?")) >= 0.0


def test_open_group_drops_its_current_and_raises_107() -> None:
    engine, interp = _running()
    before = abs(engine._chain_readings.group_currents[1])
    t = reaction_time(engine, GroupOpen(Group.B), DeviceError.GROUP_OPEN)
    hold = P.firmware.open_group_s
    assert hold <= t <= hold + 3 * PERIOD + 1e-9
    readings = engine._chain_readings
    assert readings.group_currents[1] == 0j
    assert before > 0.3  # about 0.45 A peak at 150 V before
    assert abs(engine._drive.vb) == 0.0  # the plant's group sees no voltage
    assert abs(readings.piezo_voltages[1]) > 10.0  # the board's sense sees the unloaded network
    assert abs(readings.group_currents[0]) > 0.3  # A still connected
    assert _errors(interp) == [107]
    interp.feed(b"SYST:STEP 0.2\n")
    assert float(_q(interp, "MEAS:SPE?")) < 1.0  # one group left: a standing wave
    assert _errors(interp) == []  # once per outage
    engine.faults.clear(FaultKind.GROUP_OPEN, Group.B)
    interp.feed(b"SYST:STEP 0.3\n")
    assert abs(engine._chain_readings.group_currents[1]) == pytest.approx(before, rel=0.05)
    assert float(_q(interp, "MEAS:SPE?")) > 20.0
    assert _errors(interp) == []


def test_open_rotor_group_in_dual() -> None:
    engine, interp = _running(commands=b"MODE DUAL;:" + RUNNING)
    engine.faults.inject(GroupOpen(Group.BP))
    interp.feed(b"SYST:STEP 0.05\n")
    assert _errors(interp) == [107]
    assert engine._chain_readings.group_currents[3] == 0j
    for k in range(3):
        assert abs(engine._chain_readings.group_currents[k]) > 0.3


def test_no_open_group_alarm_in_normal_running_over_the_frequency_range() -> None:
    for freq in (40000, 44000, 47500, 52000, 60000):
        _, interp = _running(commands=f"FREQ {freq};:MODE DUAL;:OUTP ON;:SYST:STEP 0.2\n".encode())
        assert 107 not in _errors(interp), freq


def test_bus_sag_above_threshold_only_lowers_what_cannot_be_reached() -> None:
    # At 300 Vpp the network has headroom: the feed-forward widens the pulses.
    engine, interp = _running()
    engine.faults.inject(SupplySag(9.5))
    interp.feed(b"SYST:STEP 0.2\n")
    assert float(_q(interp, "MEAS:VOLT? STAT")) == pytest.approx(300.0, rel=0.01)
    assert _errors(interp) == []
    # At 350 Vpp it saturates at full width and the amplitude falls with the bus.
    engine, interp = _running(commands=b"VOLT 350;:" + RUNNING)
    assert float(_q(interp, "MEAS:VOLT? STAT")) == pytest.approx(350.0, rel=0.01)
    engine.faults.inject(SupplySag(9.5))
    interp.feed(b"SYST:STEP 0.2\n")
    sagged = float(_q(interp, "MEAS:VOLT? STAT"))
    assert 250.0 < sagged < 345.0
    assert _errors(interp) == []
    engine.faults.clear_all()
    interp.feed(b"SYST:STEP 0.2\n")
    assert float(_q(interp, "MEAS:VOLT? STAT")) == pytest.approx(350.0, rel=0.01)


def test_undervoltage_holds_the_bridges_off_with_106_until_the_bus_is_back() -> None:
    engine, interp = _running()
    t = reaction_time(engine, SupplySag(8.5), DeviceError.UNDERVOLTAGE)
    hold = P.firmware.undervoltage_s
    assert hold <= t <= hold + 3 * PERIOD + 1e-9
    interp.feed(b"SYST:STEP 0.002\n")
    assert _q(interp, "OUTP?") == "0"
    assert engine.firmware.sequencer.level == 0.0
    assert _errors(interp) == [106]
    interp.feed(b"OUTP ON;:SYST:STEP 0.05\n")  # overridden while the bus is low
    assert _q(interp, "OUTP?") == "0"
    assert _errors(interp) == []  # reported once per outage
    engine.faults.clear(FaultKind.SUPPLY_SAG)
    interp.feed(b"SYST:STEP 0.01;:OUTP ON;:SYST:STEP 0.3\n")
    assert _q(interp, "OUTP?") == "1"
    assert float(_q(interp, "MEAS:VOLT? STAT")) == pytest.approx(300.0, rel=0.01)
    assert _errors(interp) == []


def test_closing_the_hard_switch_is_not_an_undervoltage() -> None:
    _, interp = _running(commands=b"SYST:POW OFF;:OUTP ON;:SYST:STEP 1\n")
    interp.feed(b"SYST:POW ON;:SYST:STEP 0.3\n")
    assert _errors(interp) == []
    assert _q(interp, "OUTP?") == "1"


def test_rotor_jam_stops_the_rotor_and_raises_104_after_half_a_second() -> None:
    engine, interp = _running()
    assert float(_q(interp, "MEAS:SPE?")) > 20.0
    t = reaction_time(engine, RotorJam(), DeviceError.STALLED)
    assert t == pytest.approx(0.5, abs=3 * PERIOD)
    assert float(_q(interp, "MEAS:SPE?")) == 0.0
    assert float(_q(interp, "MEAS:TORQ?")) > 0.0  # the held rotor's torque at the dynamometer
    assert _errors(interp) == [104]
    engine.faults.clear(FaultKind.ROTOR_JAM)
    interp.feed(b"SYST:STEP 0.5\n")
    assert float(_q(interp, "MEAS:SPE?")) > 20.0


def test_resonance_jump_moves_the_phase_at_once_like_the_thermal_drift() -> None:
    engine, interp = _running()
    phase = float(_q(interp, "MEAS:PHAS? STAT"))
    speed = float(_q(interp, "MEAS:SPE?"))
    engine.faults.inject(ResonanceJump(-400.0, Vibrator.STAT))
    interp.feed(b"SYST:STEP 0.001\n")
    jumped = float(_q(interp, "MEAS:PHAS? STAT"))
    assert abs(jumped - phase) > 1.0  # the phase detector moves in one period
    # the shifted parameters are what the thermal path derives the vibrator from
    stator, rotor = engine.faults.tuned(P.plant.stator, P.plant.rotor)
    assert_allclose(stator.resonance_hz, P.plant.stator.resonance_hz - 400.0)
    assert rotor == P.plant.rotor
    # ... and the plant runs on them (the thermal drift of 0.3 s is well under 1 Hz)
    assert engine.motor.stator.params.resonance_hz == pytest.approx(
        P.plant.stator.resonance_hz - 400.0, abs=1.0
    )
    interp.feed(b"SYST:STEP 0.3\n")
    assert float(_q(interp, "MEAS:SPE?")) != pytest.approx(speed, rel=0.01)
    engine.faults.clear(FaultKind.RESONANCE_JUMP)
    interp.feed(b"SYST:STEP 0.5\n")
    assert float(_q(interp, "MEAS:SPE?")) == pytest.approx(speed, rel=0.01)
    assert float(_q(interp, "MEAS:PHAS? STAT")) == pytest.approx(phase, abs=0.5)


def test_faults_survive_rst_and_react_again() -> None:
    engine, interp = _running()
    engine.faults.inject(SensorNack(Vibrator.ROT))
    interp.feed(b"SYST:STEP 0.01;*RST;:SYST:STEP 0.01\n")
    assert engine.faults.active() == (SensorNack(Vibrator.ROT),)
    assert 102 in _errors(interp)


def test_reaction_figures_for_every_fault() -> None:
    figures = reaction_figures(Engine)
    assert set(figures) == {
        "sensor_nack",
        "i2c_stuck",
        "sensor_frozen",
        "bridge_short",
        "group_open",
        "supply_sag_8v5",
        "rotor_jam",
    }
    assert figures["bridge_short"] <= 2 * PERIOD + 1e-9
    assert figures["sensor_nack"] <= 3 * PERIOD + 1e-9
    assert figures["rotor_jam"] == pytest.approx(0.5, abs=3 * PERIOD)
    assert all(np.isfinite(v) and v > 0 for v in figures.values())


def test_time_until_gives_up() -> None:
    from usmdrive.errors import SimulationError

    engine, _ = _running()
    with pytest.raises(SimulationError):
        time_until(engine, lambda: False, 0.005)


def test_switch_fidelity_refuses_what_it_does_not_model() -> None:
    engine = Engine(P, fidelity=Fidelity.SWITCH)
    with pytest.raises(FaultConflictError):
        engine.faults.inject(GroupOpen(Group.A))
    engine.faults.inject(SensorNack(Vibrator.STAT))  # the firmware side works in any fidelity
    engine.faults.inject(ResonanceJump(100.0))  # it retunes the vibrators: modelled there
    engine.faults.inject(SupplySag(10.0))  # the bus the bridges switch: modelled there
    assert engine.faults.active() == (
        SensorNack(Vibrator.STAT),
        ResonanceJump(100.0),
        SupplySag(10.0),
    )


def test_no_frozen_check_when_disabled() -> None:
    p = dataclasses.replace(P, firmware=dataclasses.replace(P.firmware, sensor_frozen_polls=0))
    engine, interp = _running(p)
    engine.faults.inject(SensorFrozen(Vibrator.STAT))
    interp.feed(b"SYST:STEP 0.3\n")
    assert _errors(interp) == []
