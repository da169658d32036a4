"""The switch-exact chain against an independent ODE integration of the same channel.

``tools/exact_reference.py`` writes the netlist out again and integrates it with
``solve_ivp`` and events on the diodes' commutations (and on the band where neither
conducts), from the parameter set's elements and the same gate edges. Bounds: 0.02 % of
the peak piezo voltage, pointwise (RMS) and in each period's fundamental. Before the
chain commutated inside the clock tick it was 0.70 % off in the fundamental (A' at 20 %
of full amplitude from rest) and 0.25 % RMS.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from usmdrive.modes import Direction, Mode
from usmdrive.power.envelope import channel_loads
from usmdrive.power.pwm import ChannelRegisters, PwmRegisters, channel_settings
from usmdrive.power.switch_exact import FloatingBridge, SwitchChain

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import exact_reference

BOUND = 2e-4  # of the peak piezo voltage
#: (mode, phase, a channel it drives)
MODES = ((Mode.STAT, 0.0, 0), (Mode.ROT, 0.0, 3), (Mode.DUAL, 30.0, 2), (Mode.DIFF, -60.0, 3))


def test_from_rest_at_a_fifth_of_full_amplitude(published) -> None:
    # A' in DUAL at 20 %: its current crosses zero inside dead times and goes on through
    # the other diode (0.70 % off in the fundamental with the tick rule)
    regs = exact_reference.scaled_registers(published, Mode.DUAL, 30.0, 0.2)
    out = exact_reference.compare(published, 2, [(regs, 96)])
    print(out)
    assert out["fundamental_pct"] <= 100 * BOUND
    assert out["rms_pct"] <= 100 * BOUND


def test_discontinuous_conduction_at_four_percent(published) -> None:
    # A' in DUAL at 4 %: the current reaches zero where the primary lies between the two
    # diode levels, and stays there for about 17 ticks a period (at 5 % only 4.4 with
    # the shipped network, docs/power.md)
    regs = exact_reference.scaled_registers(published, Mode.DUAL, 30.0, 0.04)
    chain = SwitchChain(published, registers=regs)
    out = exact_reference.compare(published, 2, [(regs, 48)], chain)
    print(out)
    assert out["fundamental_pct"] <= 100 * BOUND
    assert out["rms_pct"] <= 100 * BOUND
    floating = []
    chain.circuits[2].walk_period(
        regs.channels[2],
        regs,
        12.0,
        chain.x[2],
        lambda seg, topo, t0, t1, x: floating.append(
            (t1 - t0) if isinstance(topo, FloatingBridge) else 0.0
        ),
    )
    assert sum(floating) > 10.0  # ticks a period with no diode conducting


def test_through_a_soft_start(published) -> None:
    # registers rewritten every 2 periods, the widths rising to 40 % of full amplitude
    # over 2 ms: every width passes through the chain's maps and walks
    steps = 48
    schedule = [
        (exact_reference.scaled_registers(published, Mode.DUAL, 30.0, 0.4 * (k + 1) / steps), 2)
        for k in range(steps)
    ]
    out = exact_reference.compare(published, 2, schedule)
    print(out)
    assert out["fundamental_pct"] <= 100 * BOUND
    assert out["rms_pct"] <= 100 * BOUND


@pytest.mark.slow
@pytest.mark.parametrize("fraction", [0.05, 0.1, 0.2, 0.3, 0.5, 0.75, 1.0])
@pytest.mark.parametrize(("mode", "phase", "channel"), MODES)
def test_every_mode_and_amplitude_from_rest_and_settled(
    published, mode, phase, channel, fraction
) -> None:
    regs = exact_reference.scaled_registers(published, mode, phase, fraction)
    out = exact_reference.compare(published, channel, [(regs, 48)])
    chain = SwitchChain(published, registers=regs)
    chain.advance(950)  # 20 ms: the network settled
    settled = exact_reference.compare(published, channel, [(regs, 8)], chain)
    print(out, settled)
    for row in (out, settled):
        assert row["fundamental_pct"] <= 100 * BOUND
        assert row["rms_pct"] <= 100 * BOUND


@pytest.mark.slow
def test_the_scope_reproduction(published) -> None:
    # usmdrive scope --mode DUAL --freq 47500 --phase 30 --volt 60 --settle 0.02
    # --window 0.002 --linear-load: A' against the reference on the scope's registers
    from usmdrive.power.scope import ScopeSettings, run_scope

    settings = ScopeSettings(Mode.DUAL, Direction.FWD, 47500.0, 30.0, 60.0, 0.02, 0.002)
    result = run_scope(published, settings)
    regs = result.feed_forward.registers
    n = regs.period_counts
    periods = round(0.02 * published.power.pwm.clock_hz / n)  # as run_scope settles
    window = len(result.waveforms.t) // n
    trace, _ = exact_reference.run(
        published, channel_loads(published)[2], 2, [(regs, periods + window)]
    )
    want = np.abs(exact_reference.fundamental(trace, n)[-window:]).mean()
    v = result.waveforms.v_piezo[: window * n, 2].reshape(window, n)
    got = np.abs(2.0 / n * v @ np.exp(-2j * np.pi * np.arange(n) / n)).mean()
    print(got, want)
    assert got == pytest.approx(want, rel=BOUND)


@pytest.mark.slow
def test_the_issue_registers(published) -> None:
    # The registers that scope command wrote before the envelope's diode rule followed
    # the exact commutation (A' and B' one count narrower): exactly 29.170 V on A' with the
    # shipped set (29.347 V with the set before the rotor's refit for the dual curve,
    # 29.666 V before the plant's first refit, where the chain on the tick rule gave
    # 29.963 V)
    n = 2105
    channels = [
        ChannelRegisters(True, a, b)
        for a, b in ((1925, 2040), (1399, 1514), (1464, 1527), (938, 1001))
    ]
    regs = PwmRegisters(n, 10, tuple(channels))
    periods, window = 950, 96
    chain = SwitchChain(published, registers=regs)
    got = np.abs(chain.advance(periods + window).v_piezo[-window:, 2]).mean()
    trace, _ = exact_reference.run(
        published, channel_loads(published)[2], 2, [(regs, periods + window)]
    )
    want = np.abs(exact_reference.fundamental(trace, n)[-window:]).mean()
    print(got, want)
    assert want == pytest.approx(29.170, abs=5e-4)
    assert got == pytest.approx(want, rel=BOUND)


def test_a_stiff_motional_branch_takes_exact_sub_tick_steps(published) -> None:
    # A motional resistance of 1e12 ohm turns its mode by 2e4 rad per tick: Taylor steps
    # within a tick do not hold there (the walk's state blew up to 1e21 A), so the chain
    # steps such topologies by matrix exponentials. Either way of taking the branch out
    # (R1 huge, or L1 a million times larger) leaves the same circuit to 1e-6 of peak.
    c0, r1, l1, c1 = published.plant.stator.bvd()
    regs = channel_settings(Mode.DUAL, Direction.FWD, 12, 30.0, 2105, dead_counts=10)
    runs, stiff = [], []
    for load in ((c0, 1e12, l1, c1), (c0, r1, 1e6 * l1, c1)):
        chain = SwitchChain(published, loads=[load] * 4, registers=regs)
        runs.append(chain.advance(8).v_piezo[:, 0])
        stiff.append(chain.circuits[0].stiff(FloatingBridge(-0.8, 12.8)))
    peak = np.abs(runs[1]).max()
    assert peak > 1.0
    np.testing.assert_allclose(runs[0], runs[1], atol=1e-6 * peak)
    assert stiff == [True, False]
