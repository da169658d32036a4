"""The bridge spectrum against a tick-by-tick Fourier sum of the gate states."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive import params
from usmdrive.modes import Direction, Mode
from usmdrive.power.bridge import BridgeLayout
from usmdrive.power.pwm import LegState, channel_settings, leg_state

N = 2105
ORDERS = (1, 2, 3, 5, 7)


def _level(state: LegState, current_out: float, bus_v: float, diode_v: float) -> float:
    if state is LegState.HIGH:
        return bus_v
    if state is LegState.LOW:
        return 0.0
    return -diode_v if current_out >= 0.0 else bus_v + diode_v


def _tick_sum(channel, regs, bridge, bus_v, current_at):
    """Fourier coefficients of the bridge output held constant over each clock tick."""
    ticks = np.arange(regs.period_counts)
    theta = 2 * np.pi * ticks / regs.period_counts
    current = current_at(theta)
    volts = np.array([
        _level(leg_state(channel.rise_a, regs, int(t)), i, bus_v, bridge.diode_drop_v)
        - _level(leg_state(channel.rise_b, regs, int(t)), -i, bus_v, bridge.diode_drop_v)
        for t, i in zip(ticks, current, strict=True)])
    ks = np.array(ORDERS)
    a = np.outer(theta, ks)
    b = np.outer(theta + 2 * np.pi / regs.period_counts, ks)
    return volts @ ((np.exp(-1j * a) - np.exp(-1j * b)) / (1j * np.pi * ks))


@pytest.mark.parametrize("width", [0, 40, 300, N // 2])
@pytest.mark.parametrize("current", [0.6 + 0.2j, -0.3 + 0.8j])
def test_spectrum_equals_the_tick_by_tick_sum(width: int, current: complex) -> None:
    bridge = params.load().power.bridge
    regs = channel_settings(Mode.DUAL, Direction.FWD, width, 40.0, N, dead_counts=10)

    def current_at(theta):
        return (current * np.exp(1j * theta)).real + 0.1 * np.cos(3 * theta + 0.4)

    for channel in regs.channels:
        got = BridgeLayout.build(channel, regs, bridge, 12.0, ORDERS).spectrum(current_at).voltage
        assert_allclose(got, _tick_sum(channel, regs, bridge, 12.0, current_at), atol=1e-9)


def test_one_layout_serves_every_current() -> None:
    bridge = params.load().power.bridge
    regs = channel_settings(Mode.STAT, Direction.REV, 500, 0.0, N, dead_counts=10)
    channel = regs.channels[0]
    layout = BridgeLayout.build(channel, regs, bridge, 12.0, ORDERS)
    for current in (1.0 + 0j, -1j, -0.7 + 0.7j):
        def current_at(theta, current=current):
            return (current * np.exp(1j * theta)).real
        fresh = BridgeLayout.build(channel, regs, bridge, 12.0, ORDERS).spectrum(current_at)
        again = layout.spectrum(current_at)
        assert_allclose(again.voltage, fresh.voltage, rtol=0, atol=0)
        assert again.bus_switching == fresh.bus_switching
