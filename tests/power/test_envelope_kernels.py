"""The envelope chain's compiled kernels against their numpy references, and the
vectorised bridge layout against the segment-by-segment construction it replaced.

With ``USMDRIVE_JIT=0`` the kernels are their plain loop bodies: the comparisons then
check the loop forms against the numpy forms, still two implementations.
"""

from __future__ import annotations

import numpy as np
import pytest

from usmdrive import jit
from usmdrive.modes import Direction, Mode
from usmdrive.power import envelope_kernels
from usmdrive.power.bridge import BridgeLayout, _topologies
from usmdrive.power.envelope import ORDERS, EnvelopeChain
from usmdrive.power.pwm import bridge_segments, channel_settings, period_counts_for
from usmdrive.power.steady_diodes import (
    MIN_STEP,
    NEWTON_STEPS,
    SHARE_TOL,
    _fixed_point_reference,
    _periodic_response,
)

#: relative agreement of the kernels with their references (they sum in another order)
RTOL = 1e-12
BUS_V = 12.0


def _layout_by_segments(channel, regs, bridge, bus_v, orders) -> BridgeLayout:
    """The layout built piece by piece in Python lists (the construction before numpy
    expanded the dead segments)."""
    n = regs.period_counts
    ks = np.asarray(orders, dtype=int)
    start, length, src_pos, src_neg, bus_pos, bus_neg, dead = ([] for _ in range(7))
    for seg in bridge_segments(channel, regs):
        pos, neg = _topologies(seg.leg_a, seg.leg_b, bus_v, bridge.diode_drop_v)
        if neg is not None:
            pieces = seg.length
            dead.extend(range(len(start), len(start) + pieces))
            start.extend(range(seg.start, seg.start + pieces))
            length.extend([1] * pieces)
        else:
            neg, pieces = pos, 1
            start.append(seg.start)
            length.append(seg.length)
        src_pos.extend([pos.source_v] * pieces)
        src_neg.extend([neg.source_v] * pieces)
        bus_pos.extend([float(pos.bus_sign)] * pieces)
        bus_neg.extend([float(neg.bus_sign)] * pieces)
    edges = (2.0 * np.pi / n) * np.append(np.array(start, float), float(n))
    spin = np.exp(-1j * np.outer(edges, ks))
    weight = (spin[:-1] - spin[1:]) / (1j * np.pi * ks)
    dead_pieces = np.array(dead, int)
    return BridgeLayout(ks, weight, np.array(src_pos), np.array(src_neg), np.array(bus_pos),
                        np.array(bus_neg), dead_pieces, edges[:-1][dead_pieces],
                        np.array(length, float), np.array(start, float))


def _period(published) -> int:
    return period_counts_for(47500.0, published.power.pwm.clock_hz)


@pytest.mark.parametrize("compiled", [False, True])
@pytest.mark.parametrize("mode", [Mode.STAT, Mode.DUAL])
@pytest.mark.parametrize("width", [0, 7, 10, 120, 1052])
def test_layout_is_the_segment_by_segment_one(published, mode, width, compiled,
                                              monkeypatch) -> None:
    monkeypatch.setattr(jit, "ENABLED", compiled)
    n = _period(published)
    regs = channel_settings(mode, Direction.REV, width, 30.0, n, dead_counts=10,
                            trim_counts=(3.0, -2.0, 0.5, 11.0))
    for channel in regs.channels:
        got = BridgeLayout.build(channel, regs, published.power.bridge, BUS_V, ORDERS)
        want = _layout_by_segments(channel, regs, published.power.bridge, BUS_V, ORDERS)
        # the kernel divides by j π k as numpy does: equal to the last bit
        for name in ("orders", "weight", "source_pos", "source_neg", "bus_pos", "bus_neg",
                     "dead_pieces", "dead_theta", "length", "start"):
            assert np.array_equal(getattr(got, name), getattr(want, name)), name


def _layout_and_steady(published, fraction: float):
    """Channel A' in DUAL at a fraction of the full-amplitude widths, with its linear
    motional branch: (chain, layout, steady diodes, omega, motional current per volt).

    At 4 % and at 55 % the current reaches zero inside dead ticks (free shares, see
    tests/power/test_steady_diodes.py), at 20 % it does not.
    """
    env = EnvelopeChain.from_params(published)
    n = _period(published)
    ff = env.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, BUS_V)
    widths = [
        round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
    ]
    regs = channel_settings(
        Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
    )
    k = 2
    layout = env._layout(k, regs, BUS_V)
    omega = env.omega(n)
    net = env.networks[k]
    h, z_out = net.thevenin(omega, env.loop_resistance)
    return env, layout, env._steady[k], omega, h / (net.motional_impedance(omega) + z_out)


@pytest.mark.parametrize("fraction", [0.05, 0.2, 0.4, 1.0])
def test_periodic_response_kernel_is_the_reference(published, fraction) -> None:
    _, layout, steady, _, _ = _layout_and_steady(published, fraction)
    rho, cum = steady._scaled_kernel(round(float(layout.length.sum())))
    want = _periodic_response(rho, cum, layout)
    got = envelope_kernels.periodic_response(
        rho, cum, layout.start, layout.length, layout.source_pos, layout.source_neg,
        layout.dead_pieces,
    )
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=RTOL, atol=RTOL * np.abs(w).max())


def test_clear_of_zero_kernel_is_the_reference(published, monkeypatch) -> None:
    verdicts = []
    for fraction in (0.05, 0.2, 0.4, 0.7, 1.0):
        env, layout, _, omega, _ = _layout_and_steady(published, fraction)
        k = 2  # the channel _layout_and_steady's layout is of
        spec = layout.spectrum_by_sign(np.zeros(len(layout.dead_pieces)))
        for amplitude, primary_v in ((0.3, 0.0), (3.0, 5.0), (30.0, 5.0)):
            current = env._dead_current(layout, amplitude * np.exp(0.4j),
                                        np.zeros(len(ORDERS) - 1))
            monkeypatch.setattr(jit, "ENABLED", False)
            want = env._clear_of_zero(k, spec, current, omega, primary_v)
            monkeypatch.setattr(jit, "ENABLED", True)
            assert env._clear_of_zero(k, spec, current, omega, primary_v) is want
            verdicts.append(want)
    assert set(verdicts) == {True, False}  # both answers are exercised


@pytest.mark.parametrize("fraction", [0.05, 0.4, 1.0])
@pytest.mark.parametrize("linear", [False, True])
def test_shares_problem_kernel_is_the_reference(published, fraction, linear,
                                                monkeypatch) -> None:
    _, layout, steady, omega, per_volt = _layout_and_steady(published, fraction)
    gain = per_volt if linear else 0j
    monkeypatch.setattr(jit, "ENABLED", False)
    want = steady.problem(layout, 0.02 - 0.05j, omega, gain)
    monkeypatch.setattr(jit, "ENABLED", True)
    got = steady.problem(layout, 0.02 - 0.05j, omega, gain)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=RTOL, atol=RTOL * np.abs(w).max())


@pytest.mark.parametrize(("fraction", "free"), [(0.04, True), (0.2, False), (0.55, True)])
@pytest.mark.parametrize("start", ["zeros", "half"])
def test_fixed_point_kernel_is_the_reference(published, fraction, free, start) -> None:
    _, layout, steady, omega, per_volt = _layout_and_steady(published, fraction)
    a, g, low, high = steady.problem(layout, 0j, omega, per_volt)
    f0 = np.zeros(len(low)) if start == "zeros" else np.full(len(low), 0.5)
    want, want_settled = _fixed_point_reference(a, g, low, high, steady.kappa, f0)
    got, settled = envelope_kernels.fixed_point(
        a, g, low, high, steady.kappa, f0, NEWTON_STEPS, SHARE_TOL, MIN_STEP
    )
    assert want_settled
    assert bool(settled) == want_settled
    # where shares lie strictly between 0 and 1 the Newton part is exercised
    assert bool(((want > 0.0) & (want < 1.0)).any()) is free
    np.testing.assert_allclose(got, want, rtol=0.0, atol=1e-12)


def _chain_outputs(published, compiled: bool, monkeypatch) -> list[np.ndarray]:
    """Feed-forwards (narrow and wide), their scaled ramps and steady solves of one
    fresh chain, with the kernels (``compiled``) or the references."""
    monkeypatch.setattr(jit, "ENABLED", compiled)
    env = EnvelopeChain.from_params(published)
    n = _period(published)
    out = []
    for mode, amplitude in ((Mode.STAT, 150.0), (Mode.DUAL, 4.0), (Mode.DUAL, 60.0)):
        ff = env.linear_feed_forward(mode, Direction.FWD, amplitude, 30.0, n, BUS_V)
        w = env.omega(n)
        admittance = [1.0 / net.motional_impedance(w) for net in env.networks]
        out.append(np.array(ff.width_counts + ff.trim_counts + ff.offset_counts))
        offsets = ff.offset_counts
        for ratio in (0.3, 0.31, 0.6):
            step = env.scale_feed_forward(ff, ratio, mode, Direction.FWD, 30.0, BUS_V,
                                          admittance, offsets)
            offsets = step.offset_counts
            out.append(np.array(step.width_counts + step.trim_counts + offsets))
            state = env.solve_admittance(step.registers, BUS_V, admittance)
            out.extend([state.v_piezo, state.i_bridge, state.bus_current])
    return out


def test_chain_with_kernels_is_the_reference(published, monkeypatch) -> None:
    want = _chain_outputs(published, False, monkeypatch)
    got = _chain_outputs(published, True, monkeypatch)
    for g, w in zip(got, want, strict=True):
        np.testing.assert_allclose(g, w, rtol=RTOL, atol=RTOL * np.abs(w).max())
