"""The envelope and switch-exact engines, each with its own firmware and plant, agree."""

from __future__ import annotations

import numpy as np
import pytest

from usmdrive import params
from usmdrive.faults.kinds import ResonanceJump, SupplySag
from usmdrive.protocol import Interpreter
from usmdrive.sim import Engine, Fidelity
from usmdrive.sim.fidelity import engine_soft_start, piezo_trace


@pytest.mark.parametrize(("mode", "torque_nm"),
                         [("DUAL", 0.0), ("STAT", 0.2), ("ROT", 0.0), ("DIFF", 0.1)])
def test_engines_agree_through_a_soft_start(mode: str, torque_nm: float) -> None:
    # Each engine decides its own registers from its own readings, period by period.
    # Before: 5.9 % (STAT) and 8.5 % (DUAL) of full scale apart during the ramp (narrow
    # pulses: the feed-forward's diodes followed the current at the target, not at the
    # voltage the pulse gives; ramp steps scaled the bare width). DIFF at 0.1 N·m was
    # 1.06 % while ramp steps kept the anchor's trims (the diodes turn the fundamental as
    # the width moves). Measured: DUAL 0.60 %, STAT 0.62 %, ROT 0.56 %, DIFF 0.69 %
    # during the ramp, at most 0.62 % after it.
    out = engine_soft_start(params.load(), mode, torque_nm)
    assert out["ramp_pct_of_full_scale"] < 1.0, out
    assert out["after_pct_of_full_scale"] < 1.0, out


def _drive(fidelity: Fidelity) -> tuple[Engine, Interpreter]:
    engine = Engine(params.load(), fidelity=fidelity)
    return engine, Interpreter(engine.firmware)


def _run(fidelity: Fidelity, setup: bytes, *, jump_hz: float = 0.0,
         reset: bool = False) -> tuple[float, float]:
    engine, host = _drive(fidelity)
    host.feed(setup + b"OUTP ON\nSYST:STEP 0.3\n")
    if jump_hz:
        engine.faults.inject(ResonanceJump(jump_hz))
        host.feed(b"SYST:STEP 0.3\n")
    if reset:  # the fault survives *RST, and so does the retuned motor
        host.feed(b"*RST\n" + setup + b"OUTP ON\nSYST:STEP 0.3\n")
    speed = float(host.feed(b"MEAS:SPE?\n"))
    supply = float(host.feed(b"MEAS:CURR?\n"))
    return speed, supply


@pytest.mark.parametrize("mode", ["STAT", "DUAL"])
def test_engines_run_at_the_same_speed_under_load(mode: str) -> None:
    # The switch stage hands the contact's damping to its circuit as motional resistance,
    # rebuilding its maps when that moves by 0.1 %; with 2 % (the contact adds 1-4 % to
    # R1) STAT ran 0.78 % slow here, and DUAL's stator contact was never applied (its
    # groups read 1.1 % low on the same registers). Measured: within 0.2 % in speed;
    # supply current -1.4 % (STAT) and -2.3 % (DUAL).
    setup = f"MODE {mode}\nLOAD:TORQ 0.2\n".encode()
    env = _run(Fidelity.ENVELOPE, setup)
    sw = _run(Fidelity.SWITCH, setup)
    assert sw[0] == pytest.approx(env[0], rel=5e-3)
    assert sw[1] == pytest.approx(env[1], rel=0.03)


@pytest.mark.parametrize("reset", [False, True])
def test_the_switch_stage_follows_a_retune(reset: bool) -> None:
    # A resonance jump (as the temperature drift) retunes the plant's vibrators; the
    # switch-exact chain's motional branches must be re-derived from them (they were
    # kept from the parameter set: the switch engine ignored warming and the fault, and
    # after *RST, which keeps both, it ran 10.6 % fast).
    setup = b"MODE STAT\nLOAD:TORQ 0.2\n"
    before = _run(Fidelity.SWITCH, setup)
    env = _run(Fidelity.ENVELOPE, setup, jump_hz=-300.0, reset=reset)
    sw = _run(Fidelity.SWITCH, setup, jump_hz=-300.0, reset=reset)
    assert env[0] < 0.97 * before[0]  # the jump moved the resonance away
    assert sw[0] == pytest.approx(env[0], rel=5e-3)


def test_engines_agree_after_a_hard_start() -> None:
    # OUTP:RAMP 0: the plant ramps the step across its first period and its modes lag;
    # the admittance read off at that period's end (0.72 of the settled one) put 195 V
    # on a 150 V group in the envelope engine, the switch-exact one 157 V. A voltage
    # that jumped now makes the next period take the mode's settled admittance.
    setup = "OUTP:RAMP 0\nMODE STAT\nLOAD:TORQ 0.2\nOUTP ON\n"
    peaks = {fidelity: float(np.abs(piezo_trace(params.load(), fidelity, setup, 10)[:, 0]).max())
             for fidelity in (Fidelity.ENVELOPE, Fidelity.SWITCH)}
    assert peaks[Fidelity.ENVELOPE] < 166.0  # measured 163.0 (switch-exact: 158.3)
    assert peaks[Fidelity.ENVELOPE] == pytest.approx(peaks[Fidelity.SWITCH], rel=0.04)


def test_a_supply_sag_is_the_switch_exact_bridges_bus_too() -> None:
    # The switch-exact chain ran on the nominal bus, so SUPP:SAG was refused there. At
    # 9.5 V the feed-forward widens the pulses in both engines (measured: 300.05 and
    # 299.99 Vpp, 2.638 and 2.636 A); below 9 V both trip with 106.
    readings = {}
    for fidelity in (Fidelity.ENVELOPE, Fidelity.SWITCH):
        engine, host = _drive(fidelity)
        host.feed(b"LOAD:TORQ 0.2\nOUTP ON\nSYST:STEP 0.3\n")
        engine.faults.inject(SupplySag(9.5))
        host.feed(b"SYST:STEP 0.2\n")
        readings[fidelity] = [float(host.feed(q).decode())
                              for q in (b"MEAS:VOLT?\n", b"MEAS:CURR?\n")]
        engine.faults.inject(SupplySag(8.5))
        host.feed(b"SYST:STEP 0.05\n")
        assert host.feed(b"SYST:ERR?\n").decode().startswith("106,")
    env, sw = readings[Fidelity.ENVELOPE], readings[Fidelity.SWITCH]
    assert env[0] == pytest.approx(300.0, rel=3e-3)
    assert sw[0] == pytest.approx(env[0], rel=3e-3)
    assert env[1] > 2.55  # the same power from less voltage: more current than at 10 V
    assert sw[1] == pytest.approx(env[1], rel=0.02)
