"""The envelope's real state: the waveform's residual and the diodes decided from it."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.linalg import expm

from usmdrive.modes import Direction, Mode
from usmdrive.power.bridge import BridgeLayout, sinusoid
from usmdrive.power.diode_walk import DiodeWalk
from usmdrive.power.envelope import ORDERS, EnvelopeChain
from usmdrive.power.modal import ModalNetwork
from usmdrive.power.pwm import channel_settings, period_counts_for
from usmdrive.power.residual import WaveformResidual
from usmdrive.power.switch_exact import FloatingBridge, SwitchChain


def _setup(published, width: int, current: complex = 0.8 - 0.5j):
    env = EnvelopeChain.from_params(published)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    regs = channel_settings(Mode.DUAL, Direction.FWD, width, 30.0, n, dead_counts=10)
    layout = BridgeLayout.build(regs.channels[0], regs, published.power.bridge, 12.0, ORDERS)
    levels = layout.spectrum(sinusoid(current)).levels
    modal = ModalNetwork.build(
        env.networks[0], env.loop_resistance, 1.0 / published.power.pwm.clock_hz
    )
    return env, n, layout, levels, modal


def _periodic_by_expm(
    modal: ModalNetwork, layout: BridgeLayout, levels: np.ndarray, stop_tick: float
) -> np.ndarray:
    """The periodic state at ``stop_tick``, composing each piece's exact map (expm)."""

    def flow(ticks: float, level: float) -> np.ndarray:
        big = np.zeros((4, 4))
        big[:3, :3] = modal.a
        big[:3, 3] = modal.b_u * level
        return expm(big * ticks * modal.tick_s)

    period = np.eye(4)
    for length, level in zip(layout.length, levels, strict=True):
        period = flow(length, level) @ period
    # x(0) from x(0) = Phi x(0) + g
    x0 = np.linalg.solve(np.eye(3) - period[:3, :3], period[:3, 3])
    x = np.append(x0, 1.0)
    for start, length, level in zip(layout.start, layout.length, levels, strict=True):
        if start >= stop_tick:
            break
        x = flow(min(length, stop_tick - start), level) @ x
    return x[:3]


@pytest.mark.parametrize("width", [30, 400])
def test_residual_is_the_periodic_state_less_its_fundamental(published, width) -> None:
    env, n, layout, levels, modal = _setup(published, width)
    residual = WaveformResidual(modal)
    omega = env.omega(n)
    first = modal.fundamental_response(omega) * (levels @ layout.weight[:, 0])
    for tick in (0.0, 137.0, 0.37 * n, n - 3.5):
        theta = 2 * math.pi * tick / n
        want = _periodic_by_expm(modal, layout, levels, tick)
        got = residual.at(layout, levels, omega, theta) + (first * np.exp(1j * theta)).real
        np.testing.assert_allclose(got, want, rtol=1e-7, atol=1e-9 * np.abs(want).max())


def test_residual_has_no_fundamental(published) -> None:
    env, n, layout, levels, modal = _setup(published, 250)
    residual = WaveformResidual(modal)
    theta = 2 * np.pi * (np.arange(n) + 0.5) / n
    r = np.array([residual.at(layout, levels, env.omega(n), t) for t in theta])
    fundamental = 2 * (r * np.exp(-1j * theta)[:, None]).mean(axis=0)
    # the ripple is about 0.1 A and 2.5 V on the piezo; its fundamental is rounding only
    assert np.abs(r).max(axis=0)[0] > 0.05
    assert np.all(np.abs(fundamental) <= 1e-5 * np.abs(r).max(axis=0))


def _exact_shares(chain: SwitchChain, regs, layout: BridgeLayout) -> np.ndarray:
    """Share of each dead tick's mean level on the negative-current diodes' side in the
    switch-exact chain's next period (commutations inside the tick, a floating node at
    the primary's voltage), from its walk."""
    circuit = chain.circuits[0]
    shares = np.zeros(int(layout.length.sum()))

    def visit(seg, topo, t0, t1, x) -> None:
        _, neg = circuit.topologies(seg, 12.0)
        if neg is None:
            return
        if isinstance(topo, FloatingBridge):
            part = (x[2] / circuit.turns - topo.low_v) / (topo.high_v - topo.low_v)
        else:
            part = 1.0 if topo == neg else 0.0
        for k in range(math.floor(t0), math.ceil(t1)):
            shares[k] += part * (min(t1, k + 1) - max(t0, k))

    circuit.walk_period(regs.channels[0], regs, 12.0, chain.x[0], visit)
    return shares[layout.start[layout.dead_pieces].astype(int)]


@pytest.mark.parametrize("width", [12, 40, 150])
def test_walk_decides_the_diodes_the_switch_exact_chain_decides(published, width) -> None:
    # Mid-transient, a few periods after a hard start from rest: the diodes follow the
    # current the circuit has now, which a periodic current would not give. The groups'
    # motional branches are left out (L1 a million times larger: no current at 47.5 kHz;
    # a huge R1 would make the branch stiff): the walk takes the motional current as a
    # phasor, which a hard start's few periods do not hold to the milliampere.
    c0, r1, l1, c1 = published.plant.stator.bvd()
    loads = [(c0, r1, 1e6 * l1, c1)] * 4
    env = EnvelopeChain(published.power, loads)
    n = period_counts_for(47500.0, published.power.pwm.clock_hz)
    regs = channel_settings(Mode.DUAL, Direction.FWD, width, 30.0, n, dead_counts=10)
    layout = BridgeLayout.build(regs.channels[0], regs, published.power.bridge, 12.0, ORDERS)
    walk = DiodeWalk(
        ModalNetwork.build(env.networks[0], env.loop_resistance, 1.0 / published.power.pwm.clock_hz)
    )
    chain = SwitchChain(published, loads=loads, registers=regs)
    dead = layout.dead_pieces
    split = 0
    for _ in range(12):
        chain.advance(3)
        want = _exact_shares(chain, regs, layout)
        levels, bus = walk.decide(layout, chain.x[0, :3], 0j, env.omega(n), 0.0)
        got = (levels[dead] - layout.source_pos[dead]) / (
            layout.source_neg[dead] - layout.source_pos[dead]
        )
        # the walk takes the primary voltage linear over a dead segment and the loop as
        # its inductance within a tick: shares agree to a hundredth of a tick
        np.testing.assert_allclose(got, want, atol=1e-2)
        np.testing.assert_allclose(
            bus[dead], layout.bus_pos[dead] + got * (layout.bus_neg[dead] - layout.bus_pos[dead])
        )
        split += int(np.count_nonzero((want > 1e-6) & (want < 1 - 1e-6)))
    assert split > 0  # the current does commutate inside the dead ticks compared
