"""Independent reference of one switch-exact channel: an ODE solver with diode events.

The switch-exact chain (``usmdrive.power.switch_exact``) integrates the bridge, the
matching network and the BVD load in closed form between events. This is the same
netlist written out again and integrated by ``scipy.integrate.solve_ivp`` (DOP853, tight
tolerances), slowly, with nothing taken from the chain but the gate edges
(``usmdrive.power.pwm.bridge_segments``) and the element values of the parameter set
(what ``usmdrive params`` lists). While a leg is dead its body diodes follow the current
and commutate where it crosses zero (a terminal event of the solver); where the primary
voltage lies between the two diode levels neither diode conducts and the current stays
at zero until the primary leaves that band (two more events).

The tests compare the chain against it (tests/power/test_exact_reference.py) and
``usmdrive bench --only switch`` reports the error as ``switch_ref_error_pct``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.power.envelope import EnvelopeChain, channel_loads
from usmdrive.power.pwm import (
    LegState,
    PwmRegisters,
    bridge_segments,
    channel_settings,
    period_counts_for,
)
from usmdrive.power.switch_exact import SwitchChain

#: relative and absolute tolerances of the solver (A, A, V, A, V)
RTOL = 1e-11
ATOL = (1e-12, 1e-12, 1e-9, 1e-13, 1e-7)


@dataclass(frozen=True)
class Elements:
    """The channel's element values, SI units (as ``usmdrive params`` lists them)."""

    bus_v: float
    diode_v: float
    on_ohm: float
    winding_ohm: float
    series_h: float  # matching inductor plus leakage
    turns: float
    magnetizing_h: float
    c0: float
    r1: float
    l1: float
    c1: float

    @classmethod
    def of(cls, params: Params, bvd: Sequence[float]) -> Elements:
        """The elements of a channel loaded by the BVD group ``(C0, R1, L1, C1)``."""
        net, bridge = params.power.network, params.power.bridge
        c0, r1, l1, c1 = (float(v) for v in bvd)
        return cls(
            bridge.bus_voltage_v,
            bridge.diode_drop_v,
            bridge.on_resistance_ohm,
            net.winding_resistance_ohm,
            net.series_inductance_h + net.leakage_inductance_h,
            net.turns_ratio,
            net.magnetizing_inductance_h,
            c0,
            r1,
            l1,
            c1,
        )


def _leg(state: LegState, current_out: float, e: Elements) -> tuple[float, int]:
    """(node voltage V, conducting switches) of one leg; ``current_out`` its sign."""
    if state is LegState.HIGH:
        return e.bus_v, 1
    if state is LegState.LOW:
        return 0.0, 1
    # a dead leg: the low diode carries current out of the node, the high one into it
    return (-e.diode_v, 0) if current_out > 0 else (e.bus_v + e.diode_v, 0)


def _levels(seg, e: Elements) -> tuple[float, float, int, int]:
    """Bridge level with the current positive and negative, and the switches on."""
    va, sa = _leg(seg.leg_a, 1.0, e)
    vb, sb = _leg(seg.leg_b, -1.0, e)
    va_n, _ = _leg(seg.leg_a, -1.0, e)
    vb_n, _ = _leg(seg.leg_b, 1.0, e)
    return va - vb, va_n - vb_n, sa + sb, int(LegState.DEAD in (seg.leg_a, seg.leg_b))


def _rhs(e: Elements, u: float, loop_ohm: float, floating: bool):
    n = e.turns

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        i_l, i_m, v_c, i_1, v_1 = y
        di_l = 0.0 if floating else (u - loop_ohm * i_l - v_c / n) / e.series_h
        return np.array(
            [
                di_l,
                v_c / (n * e.magnetizing_h),
                (i_l / n - i_m / n - i_1) / e.c0,
                (v_c - e.r1 * i_1 - v_1) / e.l1,
                i_1 / e.c1,
            ]
        )

    return f


@dataclass
class Trace:
    """Piezo voltage (V) and primary current (A) at every sampled clock tick."""

    ticks: np.ndarray
    v_piezo: np.ndarray
    i_primary: np.ndarray


def run(
    params: Params,
    bvd: Sequence[float],
    channel: int,
    schedule: Sequence[tuple[PwmRegisters, int]],
    state: Sequence[float] | None = None,
    stride: int = 1,
) -> tuple[Trace, np.ndarray]:
    """Integrate one channel through ``schedule`` (registers, periods) from ``state``.

    Parameters
    ----------
    params : Params
        Parameter set (bridge and network values).
    bvd : sequence of 4 float
        The channel's load (C0 F, R1 ohm, L1 H, C1 F).
    channel : int
        Which channel's registers drive the bridge (0..3).
    schedule : sequence of (PwmRegisters, int)
        Register sets and how many periods each runs.
    state : sequence of 5 float, optional
        ``(i_L, i_m, v_c, i_1, v_1)`` at the start; default at rest.
    stride : int
        Sample every ``stride`` clock ticks from the start.

    Returns
    -------
    (Trace, state)
        The samples and the state at the end.
    """
    e = Elements.of(params, bvd)
    dt = 1.0 / params.power.pwm.clock_hz
    y = np.zeros(5) if state is None else np.asarray(state, float).copy()
    ticks: list[np.ndarray] = []
    volts: list[np.ndarray] = []
    amps: list[np.ndarray] = []
    origin = 0
    for regs, periods in schedule:
        segments = bridge_segments(regs.channels[channel], regs)
        for _ in range(periods):
            for seg in segments:
                t0, t1 = origin + seg.start, origin + seg.start + seg.length
                y = _segment(e, seg, y, t0, t1, dt, stride, ticks, volts, amps)
            origin += regs.period_counts
    if origin % stride == 0:  # the end, which closes the last period's samples
        ticks.append(np.array([float(origin)]))
        volts.append(np.array([y[2]]))
        amps.append(np.array([y[0]]))
    return Trace(np.concatenate(ticks), np.concatenate(volts), np.concatenate(amps)), y


def _segment(
    e: Elements,
    seg,
    y: np.ndarray,
    t0: int,
    t1: int,
    dt: float,
    stride: int,
    ticks: list,
    volts: list,
    amps: list,
) -> np.ndarray:
    """Integrate one segment of constant gates, sampling the tick grid inside it."""
    pos_v, neg_v, switches, dead = _levels(seg, e)
    loop = e.winding_ohm + switches * e.on_ohm
    t = float(t0)
    mode = _mode(y, pos_v, neg_v, e) if dead else "pos"
    for _ in range(1000):
        if mode == "float":
            y[0] = 0.0
            events = [_band(pos_v, e, -1), _band(neg_v, e, +1)]
            rhs = _rhs(e, 0.0, loop, True)
        else:
            u = pos_v if mode == "pos" else neg_v
            events = [_zero(-1 if mode == "pos" else +1)] if dead else []
            rhs = _rhs(e, u, loop, False)
        first = int(np.ceil(t))
        grid = np.arange(first + (-first) % stride, t1, stride, dtype=float)
        sol = solve_ivp(
            rhs,
            (t * dt, t1 * dt),
            y,
            method="DOP853",
            rtol=RTOL,
            atol=ATOL,
            events=events or None,
            dense_output=True,
        )
        t_end = t1 * dt
        hit = None
        if events:
            for k, times in enumerate(sol.t_events):
                if len(times) and times[0] > t * dt and (hit is None or times[0] < t_end):
                    t_end, hit = float(times[0]), k
        keep = grid[grid * dt < t_end] if hit is not None else grid
        if keep.size:
            samples = sol.sol(keep * dt)
            ticks.append(keep)
            volts.append(samples[2])
            amps.append(samples[0])
        y = sol.sol(t_end) if hit is not None else sol.y[:, -1].copy()
        if hit is None:
            return y
        t = t_end / dt
        if mode == "float":
            mode = "pos" if hit == 0 else "neg"
            y[0] = 0.0
        else:
            y[0] = 0.0
            mode = _mode(y, pos_v, neg_v, e)
    raise RuntimeError("too many diode events in one segment")


def _mode(y: np.ndarray, pos_v: float, neg_v: float, e: Elements) -> str:
    """Which diodes conduct: by the current's sign, at zero by the primary's voltage."""
    if y[0] > 0.0:
        return "pos"
    if y[0] < 0.0:
        return "neg"
    primary = y[2] / e.turns
    if primary < pos_v:
        return "pos"
    if primary > neg_v:
        return "neg"
    return "float"


def _zero(direction: int):
    def event(_t: float, y: np.ndarray) -> float:
        return y[0]

    event.terminal = True
    event.direction = direction
    return event


def _band(level: float, e: Elements, direction: int):
    def event(_t: float, y: np.ndarray) -> float:
        return y[2] / e.turns - level

    event.terminal = True
    event.direction = direction
    return event


def fundamental(trace: Trace, period_counts: int) -> np.ndarray:
    """Fundamental phasor of the piezo voltage over each whole period, V.

    ``(2/T) ∫ v e^{-jθ} dt`` with θ from 0 at each period start, by the trapezoid rule
    on samples at every clock tick (the trace sampled with ``stride`` 1).
    """
    n = period_counts
    whole = (len(trace.v_piezo) - 1) // n
    v = trace.v_piezo[: whole * n + 1]
    wave = v * np.exp(-2j * np.pi * np.arange(len(v)) / n)
    ends = 0.5 * (wave[:-1] + wave[1:])
    return 2.0 / n * ends.reshape(whole, n).sum(axis=1)


def scaled_registers(params: Params, mode: Mode, phase_deg: float, fraction: float) -> PwmRegisters:
    """The full-amplitude (300 Vpp, 47.5 kHz) feed-forward's widths scaled to
    ``fraction`` of its fundamental, trims kept (as ``bench.fidelity_amplitude_sweep``)."""
    n = period_counts_for(47500.0, params.power.pwm.clock_hz)
    ff = EnvelopeChain.from_params(params).linear_feed_forward(
        mode, Direction.FWD, 150.0, phase_deg, n, params.power.bridge.bus_voltage_v
    )
    widths = [
        round(n / np.pi * np.arcsin(fraction * np.sin(np.pi * w / n))) for w in ff.width_counts
    ]
    return channel_settings(
        mode,
        Direction.FWD,
        widths,
        phase_deg,
        n,
        dead_counts=ff.registers.dead_counts,
        trim_counts=ff.trim_counts,
    )


def compare(
    params: Params,
    channel: int,
    schedule: Sequence[tuple[PwmRegisters, int]],
    chain: SwitchChain | None = None,
    record_periods: int = 4,
) -> dict[str, float]:
    """The switch-exact chain against this reference on one channel.

    The chain runs ``schedule`` (from rest, or on from ``chain``'s state) with its cached
    maps and walks, then ``record_periods`` more periods on the last registers sampled
    at every tick; the reference integrates the same from the same state.

    Returns
    -------
    dict
        ``peak_v`` (largest ``|v|`` of the reference), ``fundamental_pct`` (largest
        difference of a period's fundamental), ``rms_pct`` and ``max_pct`` (of the
        sampled waveform), all in % of ``peak_v``.
    """
    chain = SwitchChain(params, registers=schedule[0][0]) if chain is None else chain
    start = chain.x[channel, :5].copy()
    fundamentals = []
    for k, (regs, periods) in enumerate(schedule):
        if k or chain.pwm.period_index:
            chain.write(regs)
        fundamentals.append(chain.advance(periods).v_piezo[:, channel])
    waves = chain.record(record_periods)
    last = schedule[-1][0]
    trace, _ = run(
        params, channel_loads(params)[channel], channel, [*schedule, (last, record_periods)], start
    )
    n = last.period_counts
    ref = fundamental(trace, n)
    got = np.concatenate(fundamentals)
    peak = float(np.abs(trace.v_piezo).max())
    diff = waves.v_piezo[:, channel] - trace.v_piezo[-record_periods * n - 1 : -1]
    return {
        "peak_v": peak,
        "fundamental_pct": float(100 * np.abs(got - ref[: len(got)]).max() / peak),
        "rms_pct": float(100 * np.sqrt(np.mean(diff**2)) / peak),
        "max_pct": float(100 * np.abs(diff).max() / peak),
    }
