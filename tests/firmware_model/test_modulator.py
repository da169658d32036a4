"""The PWM modulator on its own: requests and board readings in, registers out."""

from __future__ import annotations

import cmath
import dataclasses
import math

import numpy as np
import pytest

from usmdrive import params
from usmdrive.firmware_model import BridgeRequest, ChainReadings, Modulator, RegisterChange
from usmdrive.firmware_model.readings import IDLE
from usmdrive.modes import Direction, Mode
from usmdrive.power.envelope import EnvelopeChain, target_phasors
from usmdrive.power.pwm import period_counts_for

P = params.load()
DT = P.firmware.control_period_s
BUS_V = P.power.bridge.bus_voltage_v
CLOSED = (False, False, False, False)


def _request(
    amplitude_vpp: float = 300.0, mode: Mode = Mode.STAT, frequency_hz: float = 47500.0
) -> BridgeRequest:
    return BridgeRequest(
        mode=mode,
        direction=Direction.FWD,
        amplitude_vpp=amplitude_vpp,
        frequency_hz=frequency_hz,
        phase_deg=0.0,
        supply_on=True,
    )


def _modulator(**firmware: float) -> tuple[Modulator, EnvelopeChain]:
    chain = EnvelopeChain.from_params(P)
    return Modulator(chain, dataclasses.replace(P.firmware, **firmware)), chain


def _readings(
    chain: EnvelopeChain,
    request: BridgeRequest,
    volts: np.ndarray,
    motional: np.ndarray | None = None,
) -> ChainReadings:
    """What the board reads with the groups at ``volts`` (V) drawing the datasheet
    motional current at the request's target (or ``motional``, A) plus their C0's."""
    n = period_counts_for(request.frequency_hz, P.power.pwm.clock_hz)
    omega = chain.omega(n)
    if motional is None:
        motional = np.array(
            [
                t / net.motional_impedance(omega)
                for t, net in zip(_targets(request), chain.networks, strict=True)
            ]
        )
    currents = [
        m + 1j * omega * net.bvd[0] * v
        for m, v, net in zip(motional, volts, chain.networks, strict=True)
    ]
    return ChainReadings(
        tuple(complex(v) for v in volts),  # type: ignore[arg-type]
        tuple(complex(i) for i in currents),  # type: ignore[arg-type]
        (1.0, 0.0),
        BUS_V,
    )


def _targets(request: BridgeRequest) -> np.ndarray:
    return target_phasors(
        request.mode, request.direction, 0.5 * request.amplitude_vpp, request.phase_deg
    )


def _widths(registers) -> list[int]:
    return [ch.width_counts(registers.period_counts) for ch in registers.channels]


def _settled(mod: Modulator, chain: EnvelopeChain, request: BridgeRequest):
    """Power-on feed-forward, then the drive sitting at its targets past loop_settle_s."""
    first = mod.registers(request, BUS_V, IDLE, CLOSED, 0.0)
    at_target = _readings(chain, request, _targets(request))
    t = DT
    while t < P.firmware.loop_settle_s + 2 * DT:
        assert mod.registers(request, BUS_V, at_target, CLOSED, t) is first
        t += DT
    return first, at_target, t


def test_output_off_stops_the_pwm() -> None:
    mod, _ = _modulator()
    for request, bus in ((_request(0.0), BUS_V), (_request(), 0.0)):
        regs = mod.registers(request, bus, IDLE, CLOSED, 0.0)
        assert not any(ch.enabled for ch in regs.channels)


def test_power_on_feed_forward_expects_the_datasheet_load() -> None:
    mod, chain = _modulator()
    request = _request()
    regs = mod.registers(request, BUS_V, IDLE, CLOSED, 0.0)
    n = period_counts_for(request.frequency_hz, P.power.pwm.clock_hz)
    expected = chain.linear_feed_forward(
        request.mode, request.direction, 0.5 * request.amplitude_vpp, 0.0, n, BUS_V
    )
    assert regs == expected.registers
    assert mod.change is RegisterChange.NEW
    widths = _widths(regs)
    assert widths[0] > 0 and widths[1] > 0 and widths[2:] == [0, 0]  # STAT: stator only
    # the loop's first look at the settled drive is due loop_settle_s after the change
    assert mod.settle_due_s() == pytest.approx(P.firmware.loop_settle_s)


def test_registers_are_held_while_the_drive_settles_and_sits_on_target() -> None:
    mod, chain = _modulator()
    request = _request()
    first, at_target, t = _settled(mod, chain, request)
    assert mod.change is RegisterChange.HELD
    assert mod.settle_due_s() is None  # looked at the settled drive: nothing pending
    assert mod.registers(request, BUS_V, at_target, CLOSED, t) is first


def test_amplitude_loop_trims_a_low_group_by_counts_and_keeps_the_others() -> None:
    mod, chain = _modulator()
    request = _request()
    first, _, t = _settled(mod, chain, request)
    low = _targets(request)
    low[0] *= 0.99  # group A reads 1 % low; its load unchanged
    motional = np.array(
        [
            x / net.motional_impedance(chain.omega(first.period_counts))
            for x, net in zip(_targets(request), chain.networks, strict=True)
        ]
    )
    trimmed = mod.registers(request, BUS_V, _readings(chain, request, low, motional), CLOSED, t)
    assert mod.change is RegisterChange.TRIMMED
    before, after = _widths(first), _widths(trimmed)
    assert after[0] > before[0]  # wider pulse for a low voltage
    assert after[1:] == before[1:]
    # the trim moves the width by the counts the law says 1 % takes (about 1 %)
    n = first.period_counts
    law = math.pi / n / math.tan(math.pi * before[0] / n)
    assert after[0] - before[0] == round(0.01 / law)


def test_a_hysteresis_wider_than_the_error_leaves_it_alone() -> None:
    probe, chain = _modulator()
    first, _, _ = _settled(probe, chain, _request())
    n, w = first.period_counts, _widths(first)[0]
    law = math.pi / n / math.tan(math.pi * w / n)  # relative change per count
    mod, chain = _modulator(loop_hysteresis_counts=1.2 * 0.01 / law)  # a band of 1.2 %
    request = _request()
    first, _, t = _settled(mod, chain, request)
    low = _targets(request)
    low[0] *= 0.99
    motional = np.array(
        [
            x / net.motional_impedance(chain.omega(first.period_counts))
            for x, net in zip(_targets(request), chain.networks, strict=True)
        ]
    )
    assert (
        mod.registers(request, BUS_V, _readings(chain, request, low, motional), CLOSED, t) is first
    )
    assert mod.change is RegisterChange.HELD


@pytest.mark.parametrize("error", [1.03, cmath.exp(1j * math.radians(2.0))])
def test_a_group_too_far_off_redoes_the_feed_forward(error: complex) -> None:
    mod, chain = _modulator()
    request = _request()
    _, _, t = _settled(mod, chain, request)
    calls = _count_feed_forwards(chain)
    off = _targets(request)
    off[1] *= error  # beyond loop_redo (3 % > 2 %) or loop_phase_deg (2 deg > 1 deg)
    mod.registers(request, BUS_V, _readings(chain, request, off), CLOSED, t)
    assert calls == [1]


@pytest.mark.parametrize("reads_open", [True, False])
def test_an_open_group_keeps_the_load_last_seen_connected(reads_open: bool) -> None:
    mod, chain = _modulator()
    request = _request()
    first, at_target, t = _settled(mod, chain, request)
    volts = _targets(request)
    volts[1] *= 1.5  # an open lead: the unloaded network's voltage, no current
    currents = list(at_target.group_currents)
    currents[1] = 0j
    readings = dataclasses.replace(
        at_target, piezo_voltages=tuple(volts), group_currents=tuple(currents)
    )
    regs = mod.registers(request, BUS_V, readings, (False, reads_open, False, False), t)
    if reads_open:
        assert regs is first  # expects the connected load: nothing to change, nothing chased
    else:  # taken as read (-jωC0·V), the feed-forward widens the pulse for a phantom load
        assert _widths(regs)[1] > _widths(first)[1]


def _count_feed_forwards(chain: EnvelopeChain) -> list[int]:
    calls = [0]
    full = chain.feed_forward

    def counted(*args, **kwargs):
        calls[0] += 1
        return full(*args, **kwargs)

    chain.feed_forward = counted  # type: ignore[method-assign]
    return calls


def _ramp(mod: Modulator, chain: EnvelopeChain, miss: float) -> int:
    """A ramp from 150 to 300 Vpp in 3 V steps, each group reading ``miss`` times where
    the last registers aimed it; returns the full feed-forwards it took."""
    calls = _count_feed_forwards(chain)
    readings = IDLE
    for k, amplitude in enumerate(np.arange(150.0, 300.0 + 1e-9, 3.0)):
        request = _request(float(amplitude), mode=Mode.DUAL)
        before = mod.registers(request, BUS_V, readings, CLOSED, k * DT)
        assert mod.change is RegisterChange.NEW
        readings = _readings(chain, request, _targets(request) * miss)
        assert before.channels[2].enabled
    return calls[0]


@pytest.mark.parametrize("miss", [1.0, 1.002])
def test_a_ramp_is_scaled_from_its_anchor_while_the_groups_follow_it(miss: float) -> None:
    mod, chain = _modulator()
    # anchors at 150, 189, 237 and 297 Vpp: each time the ramp has left 1.25 times the
    # last; a group within ramp_track_tol (0.3 %) of the ramp does not re-anchor it
    assert _ramp(mod, chain, miss) == 4


def test_a_group_off_the_ramp_re_anchors_it() -> None:
    mod, chain = _modulator()
    # 1 % off, beyond ramp_track_tol (0.3 %): every step is a full feed-forward
    assert _ramp(mod, chain, 1.01) == 51


def test_start_afresh_forgets_the_anchor() -> None:
    mod, chain = _modulator()
    request = _request()
    first, at_target, t = _settled(mod, chain, request)
    calls = _count_feed_forwards(chain)
    mod.start_afresh()
    regs = mod.registers(request, BUS_V, at_target, CLOSED, t)
    assert calls == [1] and regs is not first and mod.change is RegisterChange.NEW


@pytest.mark.parametrize("mode", [Mode.STAT, Mode.DIFF])
def test_ramp_steps_keep_the_phase_the_anchor_aimed_at(mode: Mode) -> None:
    # From 250 to 300 Vpp the pulse edges pass the current's zero crossing: the
    # dead-time diodes turn the fundamental by about 1° there. Steps that kept the
    # anchor's trims turned the groups by up to 1.12° (the engines re-anchored on it in
    # different periods); re-trimmed at each step's check, 0.13° (under a count, 0.17°).
    chain = EnvelopeChain.from_params(P)
    n = period_counts_for(47500.0, P.power.pwm.clock_hz)
    omega = chain.omega(n)
    targets = target_phasors(mode, Direction.FWD, 125.0, 0.0)
    admittance = np.array([1.0 / net.motional_impedance(omega) for net in chain.networks])
    anchor = chain.feed_forward(mode, Direction.FWD, targets, targets * admittance, 0.0, n, BUS_V)
    offsets = anchor.offset_counts
    worst = 0.0
    for vpp in np.arange(252.0, 301.0, 3.0):
        ratio = vpp / 250.0
        step = chain.scale_feed_forward(
            anchor, ratio, mode, Direction.FWD, 0.0, BUS_V, admittance, offsets
        )
        offsets = step.offset_counts
        volts = chain.solve_admittance(step.registers, BUS_V, admittance).v_piezo
        for v, target in zip(volts, targets, strict=True):
            if target != 0:
                assert abs(v) == pytest.approx(ratio * abs(target), rel=6e-3)
                worst = max(worst, abs(math.degrees(cmath.phase(v / target))))
    assert worst < 0.2
