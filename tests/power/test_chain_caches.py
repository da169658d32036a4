"""The envelope chain's caches (layouts, Fourier tables, periodic kernels, Green's
functions, admittances) follow the registers, the bus voltage, the frequency and the
parameters: a chain that has solved other settings before answers as a fresh one."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from usmdrive.modes import Direction, Mode
from usmdrive.power.bridge import _spin_table
from usmdrive.power.envelope import ORDERS, EnvelopeChain
from usmdrive.power.pwm import channel_settings, period_counts_for

#: (fraction of the full-amplitude widths, bus voltage V, frequency Hz); settings come
#: back after others, so a stale entry would answer for them
SETTINGS = [
    (0.4, 12.0, 47500.0),
    (0.05, 12.0, 47500.0),  # registers only
    (0.05, 11.0, 47500.0),  # bus only
    (0.05, 11.0, 46800.0),  # frequency (period counts) only
    (0.4, 12.0, 46800.0),
    (0.4, 12.0, 47500.0),  # the first again
    (1.0, 12.0, 47500.0),
]


def _registers(chain: EnvelopeChain, fraction: float, frequency_hz: float):
    n = period_counts_for(frequency_hz, chain.power.pwm.clock_hz)
    ff = chain.linear_feed_forward(Mode.DUAL, Direction.FWD, 150.0, 30.0, n, 12.0)
    widths = [
        round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
    ]
    return channel_settings(
        Mode.DUAL, Direction.FWD, widths, 30.0, n, dead_counts=10, trim_counts=ff.trim_counts
    )


def _solve(chain: EnvelopeChain, regs, bus_v: float) -> np.ndarray:
    w = chain.omega(regs.period_counts)
    admittance = [1.0 / net.motional_impedance(w) for net in chain.networks]
    state = chain.solve_admittance(regs, bus_v, admittance)
    return np.concatenate((state.v_piezo, state.i_bridge, state.bus_current))


def test_a_warm_chain_answers_as_a_fresh_one(published) -> None:
    warm = EnvelopeChain.from_params(published)
    previous = None
    for fraction, bus_v, frequency_hz in SETTINGS:
        # the registers come from the warm chain's own feed-forward: its caches serve it
        regs = _registers(warm, fraction, frequency_hz)
        fresh_regs = _registers(EnvelopeChain.from_params(published), fraction, frequency_hz)
        assert regs == fresh_regs
        got = _solve(warm, regs, bus_v)
        want = _solve(EnvelopeChain.from_params(published), regs, bus_v)
        np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-9 * np.abs(want).max())
        if previous is not None:
            # every setting moves the answer: an entry kept past its change would show
            assert np.abs(got - previous).max() > 1e-3 * np.abs(want).max()
        previous = got


def test_a_parameter_change_is_a_fresh_chain(published) -> None:
    # the chain's caches belong to it; a new parameter set builds a new chain, and the
    # Fourier tables shared between chains depend on the period alone
    bridge = dataclasses.replace(published.power.bridge, diode_drop_v=1.4)
    changed = dataclasses.replace(published, power=dataclasses.replace(published.power,
                                                                       bridge=bridge))
    first = EnvelopeChain.from_params(published)
    regs = _registers(first, 0.05, 47500.0)
    before = _solve(first, regs, 12.0)
    after = _solve(EnvelopeChain.from_params(changed), regs, 12.0)
    assert np.abs(after - before).max() > 1e-3 * np.abs(before).max()
    # and the first chain still answers for its own parameters
    np.testing.assert_array_equal(_solve(first, regs, 12.0), before)


@pytest.mark.parametrize("period_counts", [1052, 1068])
def test_fourier_table_is_the_period_s(period_counts) -> None:
    table = _spin_table(period_counts, ORDERS)
    edges = 2.0 * np.pi / period_counts * np.arange(period_counts + 1)
    np.testing.assert_allclose(table, np.exp(-1j * np.outer(edges, ORDERS)), atol=1e-12)
    assert not table.flags.writeable  # layouts share it


def test_network_responses_are_the_frequency_s(published) -> None:
    chain = EnvelopeChain.from_params(published)
    for frequency_hz in (47500.0, 46800.0, 47500.0):
        w = 2.0 * np.pi * frequency_hz
        for k, net in enumerate(chain.networks):
            want = [1.0 / net.input_impedance(m * w, chain.loop_resistance) for m in ORDERS[1:]]
            np.testing.assert_array_equal(chain._ripple_admittance(k, w), want)
            assert chain._thevenin(k, w) == net.thevenin(w, chain.loop_resistance)
