"""Dead-time diodes of the envelope's periodic steady state (power/steady_diodes.py)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import expm

from usmdrive.modes import Direction, Mode
from usmdrive.power.bridge import BridgeLayout, sinusoid
from usmdrive.power.envelope import ORDERS, TAIL_SUM, EnvelopeChain, target_phasors
from usmdrive.power.modal import ModalNetwork
from usmdrive.power.pwm import channel_settings, period_counts_for
from usmdrive.power.steady_diodes import SteadyDiodes, shares_of


def _setup(published, width: int):
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    regs = channel_settings(Mode.DUAL, Direction.FWD, width, 30.0, n, dead_counts=10)
    layout = BridgeLayout.build(regs.channels[0], regs, published.power.bridge, 12.0, ORDERS)
    modal = ModalNetwork.build(
        env.networks[0], env.loop_resistance, 1.0 / published.power.pwm.clock_hz
    )
    return env, n, layout, modal


def _periodic_currents_by_expm(
    modal: ModalNetwork, layout: BridgeLayout, levels: np.ndarray, motional: complex, omega: float
) -> np.ndarray:
    """Primary current and voltage at each dead tick's start of the periodic solution,
    by expm.

    The state is augmented with ``(cos, sin)`` of the drive phase (a rotation) and a
    constant, so each piece is one exact map with the motional current as a sinusoid.
    """

    def flow(ticks: float, level: float) -> np.ndarray:
        big = np.zeros((6, 6))
        big[:3, :3] = modal.a
        big[:3, 3] = modal.b_1 * motional.real  # Re(I e^{jθ}) = I_r cos θ - I_i sin θ
        big[:3, 4] = -modal.b_1 * motional.imag
        big[3, 4], big[4, 3] = -omega, omega
        big[:3, 5] = modal.b_u * level
        return expm(big * ticks * modal.tick_s)

    start = np.array([0.0, 0.0, 0.0, 1.0, 0.0, 1.0])
    period = np.eye(6)
    for length, level in zip(layout.length, levels, strict=True):
        period = flow(length, level) @ period
    # x(0) = Phi_xx x(0) + Phi_x,rest (cos, sin, 1)(0): the oscillator comes back after a period
    x0 = np.linalg.solve(np.eye(3) - period[:3, :3], period[:3, 3:] @ start[3:])
    x = np.concatenate((x0, start[3:]))
    dead = set(layout.dead_pieces.tolist())
    out = []
    for p, (length, level) in enumerate(zip(layout.length, levels, strict=True)):
        if p in dead:
            out.append((x[0], x[2] / modal.turns_ratio))
        x = flow(length, level) @ x
    return np.array(out).T


@pytest.mark.parametrize("width", [30, 140, 400])
def test_currents_are_the_periodic_solution(published, width) -> None:
    env, n, layout, modal = _setup(published, width)
    omega = env.omega(n)
    steady = SteadyDiodes(modal)
    # some dead ticks on either diode, one between them
    levels = layout.spectrum(sinusoid(0.3 - 0.2j)).levels.copy()
    q = layout.dead_pieces[3]
    levels[q] = 0.3 * layout.source_pos[q] + 0.7 * layout.source_neg[q]
    motional = 0.02 + 0.05j
    got = steady.currents(layout, levels, motional, omega)
    want = _periodic_currents_by_expm(modal, layout, levels, motional, omega)
    for row in range(2):  # the primary current and voltage
        np.testing.assert_allclose(
            got[row], want[row], rtol=1e-7, atol=1e-9 * np.abs(want[row]).max()
        )


@pytest.mark.parametrize(
    ("fraction", "free"),
    [(0.04, True), (0.2, False), (0.4, False), (0.55, True), (0.6, True), (1.0, False)],
)
def test_shares_are_a_fixed_point_of_the_rule(published, fraction, free) -> None:
    # A' in DUAL at a fraction of the full-amplitude widths, its linear motional branch
    # drawing on it; with the shipped network and rotor the current reaches zero inside
    # dead ticks at 3-4 % and at 55-60 % (and stays there where the primary lies between
    # the diode levels): those shares are free (docs/power.md)
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    ff = env.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, 12.0)
    widths = [
        round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
    ]
    regs = channel_settings(
        Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
    )
    k = 2
    layout = BridgeLayout.build(regs.channels[k], regs, published.power.bridge, 12.0, ORDERS)
    omega = env.omega(n)
    net = env.networks[k]
    h, z_out = net.thevenin(omega, env.loop_resistance)
    per_volt = h / (net.motional_impedance(omega) + z_out)
    steady = env._steady[k]
    levels, bus = steady.decide(layout, 0j, omega, per_volt=per_volt)
    f = shares_of(layout, levels)
    motional = per_volt * complex(levels @ layout.weight[:, 0])
    current, primary = steady.currents(layout, levels, motional, omega)
    dead = layout.dead_pieces
    low, high = layout.source_pos[dead], layout.source_neg[dead]
    kappa = steady.kappa
    # the share of a tick that commutates where its current crosses zero: through the
    # other diode outside the band between the two diode levels, at zero inside it
    band = (primary - low - current / kappa) / (high - low)
    rule = np.where(
        primary < low,
        -current / (kappa * (high - primary)),
        np.where(primary > high, 1.0 - current / (kappa * (primary - low)), band),
    )
    np.testing.assert_allclose(f, np.clip(rule, 0.0, 1.0), atol=1e-7)
    # whole ticks wherever the current clears a whole tick's change on its diode
    clear = np.where(
        current > 0, current > kappa * (primary - low), -current > kappa * (high - primary)
    )
    np.testing.assert_array_equal(f[clear], (current[clear] < 0.0).astype(float))
    assert bool(np.any((f > 0.0) & (f < 1.0))) is free
    # the bus connection follows the same shares
    np.testing.assert_allclose(
        bus[dead], layout.bus_pos[dead] + f * (layout.bus_neg[dead] - layout.bus_pos[dead])
    )


@pytest.mark.parametrize("width", [300, 588])
def test_wide_pulses_keep_the_harmonic_rule(published, width) -> None:
    # Away from the zero crossings the harmonic rule's diodes are the fixed point, and
    # solve() keeps them without the periodic current when they clear its error bound.
    env, n, layout, modal = _setup(published, width)
    omega = env.omega(n)
    steady = SteadyDiodes(modal)
    h, z_out = env.networks[0].thevenin(omega, env.loop_resistance)
    motional = 0.05 - 0.06j
    regs = channel_settings(Mode.DUAL, Direction.FWD, width, 30.0, n, dead_counts=10)
    spec, current = env._harmonic_diodes(0, regs, 12.0, omega, h, z_out, motional, 0j)
    guess = shares_of(layout, spec.levels)
    assert set(np.unique(guess)) <= {0.0, 1.0}
    np.testing.assert_array_equal(steady.shares(layout, motional, omega, guess), guess)
    exact = steady.currents(layout, spec.levels, motional, omega)[0]
    primary = abs(h * spec.fundamental - z_out * motional) / env.networks[0].network.turns_ratio
    assert env._clear_of_zero(0, spec, current, omega, 1.25 * primary)
    # the bound it clears holds: the harmonic current is that close to the exact one
    variation = np.abs(np.diff(spec.levels, append=spec.levels[:1])).sum()
    mean = abs(spec.levels @ layout.length) / layout.length.sum()
    tail = (
        variation * TAIL_SUM / (np.pi * omega * env.networks[0].inductance_h)
        + mean / env.loop_resistance
    )
    assert np.abs(current - exact).max() < tail


def test_solve_load_is_solve_with_its_own_motional_current(published) -> None:
    # The linear branch's current follows the diodes; solve_load() takes it into the same
    # fixed point, so solve() given that current returns the same state.
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    ff = env.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, 12.0)
    omega = env.omega(n)
    for fraction in (0.05, 0.2, 0.3, 1.0):
        widths = [
            round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
        ]
        regs = channel_settings(
            Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
        )
        state = env.solve_linear(regs, 12.0)
        motional = [
            state.v_piezo[k] / net.motional_impedance(omega) for k, net in enumerate(env.networks)
        ]
        again = env.solve(regs, 12.0, motional)
        np.testing.assert_allclose(again.v_piezo, state.v_piezo, rtol=1e-9)
        np.testing.assert_allclose(again.bus_current, state.bus_current, rtol=1e-9)


def test_solve_does_not_depend_on_what_was_solved_before(published) -> None:
    # solve() starts registers it has solved before from their last diodes; the fixed
    # point is the same as from the harmonic rule's (checked against fresh chains)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    warm = EnvelopeChain.from_params(published)
    ff = warm.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, 12.0)
    base = target_phasors(Mode.DUAL, Direction.FWD, 150.0, 30.0) / 3000.0
    for fraction in (0.05, 0.3, 1.0):
        widths = [
            round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
        ]
        regs = channel_settings(
            Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
        )
        for turn in (1.0, 1.3 * np.exp(0.4j), 0.7 * np.exp(-0.3j)):
            motional = base * fraction * turn
            again = warm.solve(regs, 12.0, motional)
            fresh = EnvelopeChain.from_params(published).solve(regs, 12.0, motional)
            np.testing.assert_allclose(again.v_piezo, fresh.v_piezo, rtol=1e-9, atol=1e-9)
