"""The envelope and switch-exact engines, each with its own firmware and plant, agree."""

from __future__ import annotations

import pytest

from usmdrive import params
from usmdrive.faults.kinds import ResonanceJump
from usmdrive.protocol import Interpreter
from usmdrive.sim import Engine, Fidelity
from usmdrive.sim.fidelity import engine_soft_start


@pytest.mark.parametrize(("mode", "torque_nm"),
                         [("DUAL", 0.0), ("STAT", 0.2), ("ROT", 0.0), ("DIFF", 0.1)])
def test_engines_agree_through_a_soft_start(mode: str, torque_nm: float) -> None:
    # Each engine decides its own registers from its own readings, period by period.
    # Before: 5.9 % (STAT) and 8.5 % (DUAL) of full scale apart during the ramp (narrow
    # pulses: the feed-forward's diodes followed the current at the target, not at the
    # voltage the pulse gives; ramp steps scaled the bare width). Measured: 0.53-0.79 %.
    out = engine_soft_start(params.load(), mode, torque_nm)
    assert out["ramp_pct_of_full_scale"] < 1.0, out
    assert out["after_pct_of_full_scale"] < 1.0, out


def _run(fidelity: Fidelity, setup: bytes, *, jump_hz: float = 0.0) -> tuple[float, float]:
    engine = Engine(params.load(), fidelity=fidelity)
    host = Interpreter(engine.firmware)
    host.feed(setup + b"OUTP ON\nSYST:STEP 0.3\n")
    if jump_hz:
        engine.faults.inject(ResonanceJump(jump_hz))
        host.feed(b"SYST:STEP 0.3\n")
    speed = float(host.feed(b"MEAS:SPE?\n"))
    supply = float(host.feed(b"MEAS:CURR?\n"))
    return speed, supply


@pytest.mark.parametrize("mode", ["STAT", "DUAL"])
def test_engines_run_at_the_same_speed_under_load(mode: str) -> None:
    # The switch stage hands the contact's damping to its circuit as motional resistance:
    # a 2 % tolerance there left DUAL's stator contact (1.3 % of R1) out, 1.7 % slower.
    setup = f"MODE {mode}\nLOAD:TORQ 0.2\n".encode()
    env = _run(Fidelity.ENVELOPE, setup)
    sw = _run(Fidelity.SWITCH, setup)
    assert sw[0] == pytest.approx(env[0], rel=5e-3)
    assert sw[1] == pytest.approx(env[1], rel=0.03)


def test_the_switch_stage_follows_a_retune() -> None:
    # A resonance jump (as the temperature drift) retunes the plant's vibrators; the
    # switch-exact chain's motional branches must be re-derived from them (they were
    # kept from the parameter set: the switch engine ignored warming and the fault).
    setup = b"MODE STAT\nLOAD:TORQ 0.2\n"
    before = _run(Fidelity.SWITCH, setup)
    env = _run(Fidelity.ENVELOPE, setup, jump_hz=-300.0)
    sw = _run(Fidelity.SWITCH, setup, jump_hz=-300.0)
    assert env[0] < 0.97 * before[0]  # the jump moved the resonance away
    assert sw[0] == pytest.approx(env[0], rel=5e-3)
