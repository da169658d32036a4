"""Switch-exact fidelity: PWM edges at clock resolution, exact integration between edges.

Between two gate edges each channel's circuit (bridge topology + network + BVD load) is
linear and time-invariant, so a segment of ``m`` clock counts is the exact map
``x -> expm(M m dt) x`` of the augmented state below, cached per topology and length.

While a leg is dead its body diodes follow the primary current, and they commutate at
the instant it crosses zero, not at a clock tick: inside a dead segment the loop is
linear between such events, so the crossing is the root of the closed-form current
(a Taylor polynomial of the exact map over the tick it falls in). At zero current the
other diode takes over only if its level drives the current on the other way; where
the primary voltage lies between the two diode levels neither can carry it, the current
stays at zero and the dead node follows the primary (discontinuous conduction) until
the primary leaves that band or a gate edge ends the dead time.

For fixed registers and a period whose dead segments each keep one diode throughout
(with a margin the current's curvature cannot close), the whole period is one affine map
(composed once, cached); consecutive periods are applied by a block kernel over the four
channels (they are independent: the bus is stiff; :mod:`usmdrive.power.period_stack`).
A period in which a current comes near zero inside a dead segment is walked event by
event.
Intermediate samples are only computed when waveforms are recorded.

Augmented state of one channel (SI units)::

    0 i_L   primary current        5 one     constant 1 (carries the sources)
    1 i_m   magnetising current    6 e       contact voltage in the motional branch
    2 v_c   piezo voltage          7 q_bus   charge drawn from the bus (accumulator)
    3 i_1   motional current       8 q_d     diode charge, sum of |i| (accumulator)
    4 v_1   motional capacitor voltage
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from usmdrive.errors import UsageError
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.params.power import PowerParams
from usmdrive.power.bridge import BridgeTopology, has_dead_leg, topology
from usmdrive.power.envelope import channel_loads
from usmdrive.power.network import I1, IL, IM, N_STATES, VC, Bvd, MatchingNetwork
from usmdrive.power.period_stack import PeriodStack, maps_hold
from usmdrive.power.pwm import (
    N_CHANNELS,
    ChannelRegisters,
    LegState,
    PwmGenerator,
    PwmRegisters,
    Segment,
    bridge_segments,
    channel_settings,
    dead_counts_for,
    period_counts_for,
)
from usmdrive.power.switch_kernel import CURVATURE_MARGIN

ONE, EMF, QBUS, QDIODE = 5, 6, 7, 8
N_AUG = 9
#: period maps kept per channel before the cache is flushed (a ramp visits many widths)
MAX_CACHED_PATTERNS = 2048
#: segments up to 2**MAX_SEGMENT_BITS - 1 clock counts (period counter N < 16384)
MAX_SEGMENT_BITS = 14
#: Taylor terms of a step within one tick: the network's fastest mode turns by 0.003 rad
#: per tick, so the ninth term is below 1e-27 of the state
TAYLOR_ORDER = 8
#: terms of e^{-j w t} within one tick (w dt <= 2 pi / 1666)
DEMOD_ORDER = 6
#: points per tick at which a run's event function is sampled where it nears zero; the
#: first sign change brackets the earliest root
ROOT_SAMPLES = 8
#: bracketed Newton steps of a root (each at least halves the bracket)
ROOT_STEPS = 60
#: relative width (of a tick) at which a root counts as found
ROOT_TOL = 1e-13
#: events followed within one dead segment before its rest is taken as it runs
MAX_EVENTS = 64
#: a mode turning faster than this per tick (rad) makes a topology stiff (see stiff())
STIFF_LIMIT = 0.05


@dataclass(frozen=True)
class FloatingBridge:
    """A dead leg whose body diodes both block: the current stays at zero.

    The primary voltage ``v_c / n`` lies between the bridge levels the two diodes would
    give, so either would drive the current back to zero; the dead node follows the
    primary and the bridge output is ``v_c / n``.

    Attributes
    ----------
    low_v, high_v : float
        Bridge level with the diodes of a positive / negative current, V (low < high).
    """

    low_v: float
    high_v: float
    switches_on: int = 0
    bus_sign: int = 0
    diode_sign: int = 0


Topology = BridgeTopology | FloatingBridge
#: ``visit(segment, topology, t0, t1, x)``: a piece of a period from tick ``t0`` to ``t1``
#: (period ticks, fractional at commutations) entered in state ``x``
PieceVisit = Callable[[Segment, Topology, float, float, np.ndarray], None]


@dataclass(frozen=True)
class PeriodMap:
    """One channel's PWM period as an affine map of the augmented state.

    Valid for a start state where every dead segment keeps its diode throughout:
    ``min(check_rows x) > CURVATURE_MARGIN max|curve_rows x|``.

    Attributes
    ----------
    phi : ndarray (9, 9)
        State at the period end from the state at its start.
    phasor_rows : ndarray of complex (3, 9)
        Fundamental phasors of v_c, i_L and i_1 over the period from the start state.
    check_rows : ndarray (n_rows, 9)
        The current, signed by the diode assumed, at both ends of every dead segment,
        from the start state (A).
    curve_rows : ndarray (n_rows, 9)
        Its second derivative there times the segment's length squared (A; see
        :meth:`ChannelCircuit.held_rows`).
    signs : tuple of bool
        Current sign (>= 0) assumed in each dead segment.
    """

    phi: np.ndarray
    phasor_rows: np.ndarray
    check_rows: np.ndarray
    curve_rows: np.ndarray
    signs: tuple[bool, ...]

    def holds(self, x: np.ndarray) -> bool:
        """True when the diodes assumed hold over the period entered in ``x``."""
        if not len(self.signs):
            return True
        return bool(maps_hold(self.check_rows @ x, self.curve_rows @ x))


@dataclass(frozen=True)
class PeriodWalk:
    """One channel's period walked event by event.

    Attributes
    ----------
    x : ndarray (9,)
        State at the period end.
    phasors : ndarray of complex (3,)
        Fundamental phasors of v_c, i_L and i_1 over the period.
    signs : tuple of bool or None
        The diode of each dead segment where every one kept its diode with the margin a
        :class:`PeriodMap` asks; None where a current commutated or came near zero.
    """

    x: np.ndarray
    phasors: np.ndarray
    signs: tuple[bool, ...] | None


@dataclass(frozen=True)
class _FixedStretch:
    """Consecutive segments without a dead leg: the state map and the demodulation rows
    (v_c, i_L, i_1, per unit of the period's normalisation) from the stretch's start."""

    phi: np.ndarray
    rows: np.ndarray


@dataclass(frozen=True)
class _Held:
    """A dead segment with one diode throughout: its map, demodulation rows, and the
    signed current and its curvature at every tick boundary (rows on the entry state)."""

    phi: np.ndarray
    rows: np.ndarray
    check: np.ndarray
    curve: np.ndarray


@dataclass(frozen=True)
class _DeadSegment:
    """A dead segment's maps for either diode held throughout."""

    pos: _Held
    neg: _Held


class ChannelCircuit:
    """Exact segment maps of one channel (cached per topology and length).

    Parameters
    ----------
    network : MatchingNetwork
        The channel's network and BVD load.
    power : PowerParams
        Bridge and PWM parameters.
    """

    def __init__(self, network: MatchingNetwork, power: PowerParams) -> None:
        self.network = network
        self.bridge = power.bridge
        self.tick_s = 1.0 / power.pwm.clock_hz
        self.turns = network.network.turns_ratio
        self._segment_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._pattern_cache: dict[tuple, PeriodMap] = {}
        self._tick_powers: dict[Topology, np.ndarray] = {}
        self._binary_powers: dict[tuple, list[np.ndarray]] = {}
        self._taylor: dict[Topology, np.ndarray] = {}
        self._events: dict[Topology, tuple[np.ndarray, np.ndarray]] = {}
        self._legs: dict[tuple, tuple[BridgeTopology, BridgeTopology | None]] = {}
        self._plans: dict[tuple, list] = {}
        self._stiff: dict[Topology, bool] = {}
        self._tick_steps: dict[Topology, np.ndarray] = {}

    def generator(self, topo: Topology) -> np.ndarray:
        """Augmented 9x9 state matrix of a topology, 1/s."""
        loop_r = (
            self.network.network.winding_resistance_ohm
            + topo.switches_on * self.bridge.on_resistance_ohm
        )
        a, b_u, b_e = self.network.state_matrices(loop_r)
        m = np.zeros((N_AUG, N_AUG))
        m[:N_STATES, :N_STATES] = a
        m[:N_STATES, EMF] = b_e
        if isinstance(topo, FloatingBridge):
            m[IL] = 0.0  # no diode conducts: the current stays at zero
            return m
        m[:N_STATES, ONE] = b_u * topo.source_v
        m[QBUS, IL] = topo.bus_sign
        m[QDIODE, IL] = topo.diode_sign
        return m

    def topologies(
        self, seg: Segment, bus_v: float
    ) -> tuple[BridgeTopology, BridgeTopology | None]:
        """A segment's topology with the current positive, and negative where a leg is
        dead (None where the current's sign does not matter); cached."""
        key = (seg.leg_a, seg.leg_b, bus_v)
        hit = self._legs.get(key)
        if hit is None:
            drop = self.bridge.diode_drop_v
            pos = topology(seg, True, bus_v, drop)
            hit = (pos, topology(seg, False, bus_v, drop) if has_dead_leg(seg) else None)
            self._legs[key] = hit
        return hit

    def segment_map(
        self, topo: Topology, length: int, period_counts: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Exact map and demodulation integral of a segment.

        Returns
        -------
        (E, F)
            ``E = expm(M tau)``; ``F = integral_0^tau expm((M - j w) s) ds`` with
            ``w = 2 pi / (N dt)``, for the fundamental phasor.
        """
        key = (topo, length, period_counts)
        hit = self._segment_cache.get(key)
        if hit is not None:
            return hit
        omega = 2.0 * math.pi / (period_counts * self.tick_s)
        tau = length * self.tick_s
        block = self._block_power(topo, period_counts, length)
        # the top-left block is expm((M - j w) tau); undoing the shift gives expm(M tau)
        e = (block[:N_AUG, :N_AUG] * cmath.exp(1j * omega * tau)).real
        f = block[:N_AUG, N_AUG:]
        self._segment_cache[key] = (e, f)
        return e, f

    def _block_power(self, topo: Topology, period_counts: int, length: int) -> np.ndarray:
        """``expm(B length dt)`` of the Van Loan block ``B = [[M - j w, I], [0, 0]]``.

        One ``scipy.linalg.expm`` per topology and frequency (one clock tick), then exact
        binary powers: a segment of any length costs at most a dozen 18x18 products.
        """
        key = (topo, period_counts)
        powers = self._binary_powers.get(key)
        if powers is None:
            omega = 2.0 * math.pi / (period_counts * self.tick_s)
            big = np.zeros((2 * N_AUG, 2 * N_AUG), complex)
            big[:N_AUG, :N_AUG] = self.generator(topo) - 1j * omega * np.eye(N_AUG)
            big[:N_AUG, N_AUG:] = np.eye(N_AUG)
            powers = [expm(big * self.tick_s)]
            # its top-left block is a tick's map shifted by e^{-j w dt}: the tick's own
            # map, for tick_powers (an expm fewer per topology)
            self._tick_steps.setdefault(
                topo, (powers[0][:N_AUG, :N_AUG] * cmath.exp(1j * omega * self.tick_s)).real
            )
            for _ in range(MAX_SEGMENT_BITS - 1):
                powers.append(powers[-1] @ powers[-1])
            self._binary_powers[key] = powers
        if length >= 1 << MAX_SEGMENT_BITS:
            raise UsageError(f"segment of {length} counts is longer than supported")
        out = np.eye(2 * N_AUG, dtype=complex)
        bit = 0
        while length:
            if length & 1:
                out = powers[bit] @ out
            length >>= 1
            bit += 1
        return out

    def tick_powers(self, topo: Topology, count: int) -> np.ndarray:
        """``expm(M k dt)`` for k = 0..count-1, stacked (for dense waveform samples)."""
        have = self._tick_powers.get(topo)
        if have is None or len(have) < count:
            step = self._tick_steps.get(topo)
            if step is None:
                step = expm(self.generator(topo) * self.tick_s)
                self._tick_steps[topo] = step
            out = np.empty((max(count, 2), N_AUG, N_AUG))
            out[0] = np.eye(N_AUG)
            for k in range(1, len(out)):
                out[k] = step @ out[k - 1]
            self._tick_powers[topo] = out
            have = out
        return have[:count]

    def taylor(self, topo: Topology) -> np.ndarray:
        """``(M dt)^j / j!`` for j = 0..TAYLOR_ORDER: ``x(s dt) = sum_j s^j P_j x``."""
        hit = self._taylor.get(topo)
        if hit is None:
            step = self.generator(topo) * self.tick_s
            hit = np.empty((TAYLOR_ORDER + 1, N_AUG, N_AUG))
            hit[0] = np.eye(N_AUG)
            for j in range(1, TAYLOR_ORDER + 1):
                hit[j] = step @ hit[j - 1] / j
            self._taylor[topo] = hit
        return hit

    def propagate(self, topo: Topology, x: np.ndarray, ticks: float) -> np.ndarray:
        """State ``ticks`` (any real >= 0) after ``x`` in topology ``topo``."""
        whole = math.floor(ticks)
        frac = ticks - whole
        if whole:
            x = self.tick_powers(topo, whole + 1)[whole] @ x
        if frac > 0.0:
            if self.stiff(topo):
                return expm(self.generator(topo) * (frac * self.tick_s)) @ x
            x = _polyval(frac, self.taylor(topo) @ x)
        return x

    def stiff(self, topo: Topology) -> bool:
        """True where a mode turns by more than ``STIFF_LIMIT`` per tick (e.g. a motional
        branch of huge resistance): Taylor steps within a tick do not hold there, and
        sub-tick maps are matrix exponentials instead (slow, exact)."""
        hit = self._stiff.get(topo)
        if hit is None:
            rate = np.abs(np.linalg.eigvals(self.generator(topo) * self.tick_s)).max()
            hit = bool(rate > STIFF_LIMIT)
            self._stiff[topo] = hit
        return hit

    def _fraction(self, topo: Topology, ticks: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`segment_map` for a length of ``ticks`` (any real), by one ``expm``."""
        omega = 2.0 * math.pi / (n * self.tick_s)
        tau = ticks * self.tick_s
        big = np.zeros((2 * N_AUG, 2 * N_AUG), complex)
        big[:N_AUG, :N_AUG] = self.generator(topo) - 1j * omega * np.eye(N_AUG)
        big[:N_AUG, N_AUG:] = np.eye(N_AUG)
        block = expm(big * tau)
        return (block[:N_AUG, :N_AUG] * cmath.exp(1j * omega * tau)).real, block[:N_AUG, N_AUG:]

    def samples(self, topo: Topology, x: np.ndarray, offsets: np.ndarray) -> np.ndarray:
        """States at ``offsets`` ticks after ``x`` (ascending, one fractional part)."""
        frac = float(offsets[0] - math.floor(offsets[0]))
        if frac > 0.0:
            x = self.propagate(topo, x, frac)
        whole = np.rint(offsets - frac).astype(int)
        return self.tick_powers(topo, int(whole[-1]) + 1)[whole] @ x

    def event_rows(self, topo: Topology) -> tuple[np.ndarray, np.ndarray]:
        """Rows ``g = W x`` that stay positive while ``topo`` holds, and ``W (M dt)^2``.

        A conducting diode holds while its current keeps its sign; a floating leg while
        the primary voltage stays inside the band between the two diode levels.
        """
        hit = self._events.get(topo)
        if hit is None:
            if isinstance(topo, FloatingBridge):
                w = np.zeros((2, N_AUG))
                w[0, VC], w[0, ONE] = 1.0 / self.turns, -topo.low_v
                w[1, VC], w[1, ONE] = -1.0 / self.turns, topo.high_v
            else:
                w = np.zeros((1, N_AUG))
                w[0, IL] = 1.0 if topo.diode_sign >= 0 else -1.0
            hit = (w, 2.0 * w @ self.taylor(topo)[2])
            self._events[topo] = hit
        return hit

    def held_rows(self, topo: BridgeTopology, length: int) -> tuple[np.ndarray, np.ndarray]:
        """Rows on a dead segment's entry state that show its diode holds throughout.

        The signed current at the segment's two ends, and its second derivative there
        times ``length^2`` (per tick squared): the current dips below the line between
        its ends by at most ``length^2 / 8`` of its largest curvature, so ends above
        ``CURVATURE_MARGIN`` times the curvature rows keep the sign over the segment.
        """
        w, c = self.event_rows(topo)
        ends = self.tick_powers(topo, length + 1)[[0, length]]  # (2, 9, 9)
        return w[0] @ ends, float(length) ** 2 * (c[0] @ ends)

    def walk_period(
        self,
        channel: ChannelRegisters,
        regs: PwmRegisters,
        bus_v: float,
        x0: np.ndarray,
        visit: PieceVisit | None = None,
    ) -> PeriodWalk:
        """One period from ``x0``, every diode commutation at the instant it happens.

        Parameters
        ----------
        channel, regs : ChannelRegisters, PwmRegisters
            The channel's registers and the set they belong to.
        bus_v : float
            Bus voltage, V.
        x0 : ndarray (9,)
            Augmented state at the period start.
        visit : callable, optional
            Called for every piece of constant topology (see :data:`PieceVisit`).
        """
        n = regs.period_counts
        x = x0.copy()
        acc = np.zeros(3, complex)
        signs: list[bool] = []
        clean = True
        g_min, curve_max = math.inf, 0.0
        plan = self._plan(channel, regs, bus_v) if visit is None else None
        steps = (
            plan if plan is not None else [(seg, None) for seg in bridge_segments(channel, regs)]
        )
        for seg, step in steps:
            if isinstance(step, _FixedStretch):
                acc += step.rows @ x
                x = step.phi @ x
                continue
            if isinstance(step, _DeadSegment):
                held = step.pos if x[IL] > 0.0 else step.neg if x[IL] < 0.0 else None
                if held is not None:
                    g = held.check @ x
                    c = float(np.abs(held.curve @ x).max())
                    if g.min() > CURVATURE_MARGIN * c:
                        # one diode throughout, with a margin no dip inside it closes
                        acc += held.rows @ x
                        x = held.phi @ x
                        signs.append(bool(held is step.pos))
                        g_min, curve_max = min(g_min, float(g.min())), max(curve_max, c)
                        continue
            pos, neg = self.topologies(seg, bus_v)
            if neg is None:
                if visit is not None:
                    visit(seg, pos, seg.start, seg.start + seg.length, x)
                e, f = self.segment_map(pos, seg.length, n)
                acc += cmath.exp(-2j * math.pi * seg.start / n) * (f[_PICK] @ x)
                x = e @ x
                continue
            x = self._dead_segment(seg, pos, neg, x, n, acc, visit)
            clean = False  # near zero (or walked for its pieces): no map from this period
        acc *= 2.0 / (n * self.tick_s)
        if clean and signs and not g_min > CURVATURE_MARGIN * curve_max:
            clean = False
        return PeriodWalk(x, acc, tuple(signs) if clean else None)

    def _plan(
        self, channel: ChannelRegisters, regs: PwmRegisters, bus_v: float
    ) -> list[tuple[Segment, _FixedStretch | _DeadSegment]]:
        """A period's segments with their maps prepared (cached): consecutive segments
        without a dead leg composed into one stretch, each dead segment's maps for either
        diode held throughout."""
        key = (channel, regs.period_counts, regs.dead_counts, bus_v)
        hit = self._plans.get(key)
        if hit is not None:
            return hit
        n = regs.period_counts
        out: list[tuple[Segment, _FixedStretch | _DeadSegment]] = []
        phi, rows, first = np.eye(N_AUG), np.zeros((3, N_AUG), complex), None
        for seg in bridge_segments(channel, regs):
            pos, neg = self.topologies(seg, bus_v)
            turn = cmath.exp(-2j * math.pi * seg.start / n)
            if neg is None:
                e, f = self.segment_map(pos, seg.length, n)
                rows = rows + turn * (f[_PICK] @ phi)
                phi = e @ phi
                first = first or seg
                continue
            if first is not None:
                out.append((first, _FixedStretch(phi, rows)))
                phi, rows, first = np.eye(N_AUG), np.zeros((3, N_AUG), complex), None
            held = []
            for topo in (pos, neg):
                e, f = self.segment_map(topo, seg.length, n)
                held.append(_Held(e, turn * f[_PICK], *self.held_rows(topo, seg.length)))
            out.append((seg, _DeadSegment(held[0], held[1])))
        if first is not None:
            out.append((first, _FixedStretch(phi, rows)))
        if len(self._plans) >= MAX_CACHED_PATTERNS:
            self._plans.clear()
        self._plans[key] = out
        return out

    def _entry(self, x: np.ndarray, pos: BridgeTopology, neg: BridgeTopology) -> Topology:
        """The topology a dead segment takes in state ``x``."""
        if x[IL] > 0.0:
            return pos
        if x[IL] < 0.0:
            return neg
        primary = x[VC] / self.turns
        if primary < pos.source_v:
            return pos  # the positive-current diodes' level drives the current up
        if primary > neg.source_v:
            return neg
        return FloatingBridge(pos.source_v, neg.source_v)

    def _dead_segment(
        self,
        seg: Segment,
        pos: BridgeTopology,
        neg: BridgeTopology,
        x: np.ndarray,
        n: int,
        acc: np.ndarray,
        visit: PieceVisit | None,
    ) -> np.ndarray:
        """Walk a dead segment from ``x`` event by event, adding its phasor integrals to
        ``acc``; the state at its end."""
        t, end = float(seg.start), float(seg.start + seg.length)
        topo = self._entry(x, pos, neg)
        runs = 0
        while True:
            runs += 1
            t1, x1, hit = self._run(topo, x, t, end, n, acc, runs < MAX_EVENTS)
            if visit is not None:
                visit(seg, topo, t, t1, x)
            if hit is None:
                return x1
            x, t = x1, t1
            if isinstance(topo, FloatingBridge):
                # the primary left the band through one diode's level: that diode takes
                # the current up from zero
                topo = pos if hit == 0 else neg
            else:
                x[IL] = 0.0
                topo = self._entry(x, pos, neg)

    def _run(
        self,
        topo: Topology,
        x: np.ndarray,
        t0: float,
        end: float,
        n: int,
        acc: np.ndarray,
        search: bool,
    ) -> tuple[float, np.ndarray, int | None]:
        """Run ``topo`` from tick ``t0`` (state ``x``) to its first event or to ``end``.

        Returns the tick reached, the state there, and which event row hit zero (None at
        ``end``).
        """
        w, curve = self.event_rows(topo)
        head = math.ceil(t0) - t0
        if head > 0.0:
            h = min(head, end - t0)
            if search:
                root = self._root(topo, w, x, h)
                if root is not None:
                    s, row = root
                    return t0 + s, self._piece(topo, x, t0, s, n, acc), row
            x = self._piece(topo, x, t0, h, n, acc)
            t0 += h
        k0 = round(t0)
        m = round(end) - k0
        if m <= 0:
            return end, x, None
        states = self.tick_powers(topo, m + 1) @ x  # (m + 1, 9) at the tick boundaries
        g = states @ w.T
        c = np.abs(states @ curve.T)
        margin = CURVATURE_MARGIN * float(c.max())
        if search:
            low = np.minimum(g[:-1], g[1:]).min(axis=1) <= margin
            for j in np.flatnonzero(low):
                root = self._root(topo, w, states[j], 1.0)
                if root is None:
                    continue
                s, row = root
                if j:
                    self._piece(topo, x, float(k0), float(j), n, acc)
                x1 = self._piece(topo, states[j], float(k0 + j), s, n, acc)
                return k0 + j + s, x1, row
        self._piece(topo, x, float(k0), float(m), n, acc)
        return end, states[m], None

    def _root(
        self, topo: Topology, w: np.ndarray, x: np.ndarray, h: float
    ) -> tuple[float, int] | None:
        """Earliest zero of an event row within ``(0, h]`` ticks from ``x``, and its row."""
        if self.stiff(topo):
            return self._stiff_root(topo, w, x, h)
        coef = (self.taylor(topo) @ x) @ w.T  # (order + 1, rows): g(s) = sum_j s^j coef_j
        # a row that starts at exactly zero (the current from a commutation) is searched
        # as g(s) / s, which has the sign g takes just after the start
        for row in np.flatnonzero(coef[0] == 0.0):
            coef[:, row] = np.append(coef[1:, row], 0.0)
        # sampled at h * _SAMPLES: the coefficients scaled by h^j
        scaled = coef * (h**_ORDERS)[:, None]
        values = _SAMPLE_POWERS @ scaled
        s = h * _SAMPLES
        best: tuple[float, int] | None = None
        for row in range(coef.shape[1]):
            col = values[:, row]
            if not col[0] > 0.0:
                continue  # already outside (rounding at its own event): not this run's
            below = np.flatnonzero(col[1:] <= 0.0)
            if not below.size:
                continue
            k = int(below[0]) + 1
            if best is not None and s[k - 1] >= best[0]:
                continue
            root = _bracketed_root(coef[:, row], float(s[k - 1]), float(s[k]))
            if best is None or root < best[0]:
                best = (root, row)
        return best

    def _stiff_root(
        self, topo: Topology, w: np.ndarray, x: np.ndarray, h: float
    ) -> tuple[float, int] | None:
        """:meth:`_root` by bisection on exact maps (for a stiff topology)."""
        m = self.generator(topo) * self.tick_s

        def g(s: float) -> np.ndarray:
            return w @ (expm(m * s) @ x)

        s = h * _SAMPLES
        values = np.array([w @ x, *(g(v) for v in s[1:])])
        best: tuple[float, int] | None = None
        for row in range(w.shape[0]):
            col = values[:, row]
            below = np.flatnonzero(col[1:] <= 0.0)
            if not below.size or not col[0] >= 0.0:
                continue
            lo, hi = float(s[below[0]]), float(s[below[0] + 1])
            while hi - lo > ROOT_TOL * 1e4:
                mid = 0.5 * (lo + hi)
                if g(mid)[row] > 0.0:
                    lo = mid
                else:
                    hi = mid
            if best is None or hi < best[0]:
                best = (hi, row)
        return best

    def _piece(
        self, topo: Topology, x: np.ndarray, t0: float, ticks: float, n: int, acc: np.ndarray
    ) -> np.ndarray:
        """State ``ticks`` after ``x`` (entered at period tick ``t0``); adds the piece's
        demodulation integrals of (v_c, i_L, i_1) to ``acc``."""
        if ticks <= 0.0:
            return x
        turn = cmath.exp(-2j * math.pi * t0 / n)
        if t0 == round(t0) and ticks == round(ticks):
            e, f = self.segment_map(topo, round(ticks), n)
            acc += turn * (f[_PICK] @ x)
            return e @ x
        whole = math.floor(ticks)
        if whole:
            e, f = self.segment_map(topo, whole, n)
            acc += turn * (f[_PICK] @ x)
            x = e @ x
            t0 += whole
            turn = cmath.exp(-2j * math.pi * t0 / n)
        frac = ticks - whole
        if self.stiff(topo):
            e, f = self._fraction(topo, frac, n)
            acc += turn * (f[_PICK] @ x)
            return e @ x
        coef = self.taylor(topo) @ x  # (order + 1, 9)
        acc += turn * self.tick_s * (_demod_weights(frac, 2.0 * math.pi / n) @ coef[:, _PICK])
        return _polyval(frac, coef)

    def period_map(
        self, channel: ChannelRegisters, regs: PwmRegisters, bus_v: float, signs: tuple[bool, ...]
    ) -> PeriodMap:
        """Compose (or fetch) the affine period map for one diode per dead segment."""
        key = (channel, regs.period_counts, regs.dead_counts, bus_v, signs)
        hit = self._pattern_cache.get(key)
        if hit is not None:
            return hit
        if len(self._pattern_cache) >= MAX_CACHED_PATTERNS:
            self._pattern_cache.clear()
            self._segment_cache.clear()
        n = regs.period_counts
        prefix = np.eye(N_AUG)
        rows = np.zeros((3, N_AUG), complex)
        check, curve = [], []
        k_dead = 0
        for seg in bridge_segments(channel, regs):
            pos, neg = self.topologies(seg, bus_v)
            topo = pos
            if neg is not None:
                topo = pos if signs[k_dead] else neg
                k_dead += 1
                held_check, held_curve = self.held_rows(topo, seg.length)
                check.append(held_check @ prefix)
                curve.append(held_curve @ prefix)
            e, f = self.segment_map(topo, seg.length, n)
            rows += cmath.exp(-2j * math.pi * seg.start / n) * (f[_PICK] @ prefix)
            prefix = e @ prefix
        rows *= 2.0 / (n * self.tick_s)
        pmap = PeriodMap(
            prefix,
            rows,
            np.concatenate(check).reshape(-1, N_AUG) if check else np.zeros((0, N_AUG)),
            np.concatenate(curve).reshape(-1, N_AUG) if curve else np.zeros((0, N_AUG)),
            signs,
        )
        self._pattern_cache[key] = pmap
        return pmap


#: the demodulated states: piezo voltage, primary current, motional current
_PICK = [VC, IL, I1]
#: powers of a Taylor polynomial
_ORDERS = np.arange(TAYLOR_ORDER + 1)
#: where a tick's event function is sampled, and those points' powers
_SAMPLES = np.linspace(0.0, 1.0, ROOT_SAMPLES + 1)
_SAMPLE_POWERS = _SAMPLES[:, None] ** _ORDERS[None, :]
#: demodulation weights per phase step (see _demod_weights)
_DEMOD_TABLES: dict[float, tuple[np.ndarray, np.ndarray]] = {}


def _polyval(s: float, coef: np.ndarray) -> np.ndarray:
    """``sum_j s^j coef[j]`` over the leading axis."""
    return (s ** _ORDERS[: len(coef)]) @ coef


def _demod_weights(h: float, phase_per_tick: float) -> np.ndarray:
    """``int_0^h s^j e^{-j phi s} ds`` for j = 0..TAYLOR_ORDER (``phi`` rad per tick)."""
    table = _DEMOD_TABLES.get(phase_per_tick)
    if table is None:
        j = np.arange(TAYLOR_ORDER + 1)[:, None]
        k = np.arange(DEMOD_ORDER + 1)[None, :]
        factorial = np.array([math.factorial(int(v)) for v in k[0]], float)
        table = ((-1j * phase_per_tick) ** k / factorial / (j + k + 1), j + k + 1)
        _DEMOD_TABLES[phase_per_tick] = table
    weight, power = table
    return (weight * (h ** np.arange(TAYLOR_ORDER + DEMOD_ORDER + 2))[power]).sum(axis=1)


def _bracketed_root(coef: np.ndarray, lo: float, hi: float) -> float:
    """Root of ``sum_j s^j coef[j]`` in ``[lo, hi]`` where it is > 0 at lo, <= 0 at hi.

    Newton steps, each kept inside the bracket (else a bisection), the bracket shrunk
    by the sign at every iterate.
    """
    c = [float(v) for v in coef[::-1]]  # highest power first, for Horner
    d = [float(v) * k for v, k in zip(coef[:0:-1], range(len(coef) - 1, 0, -1), strict=True)]
    s = 0.5 * (lo + hi)
    for _ in range(ROOT_STEPS):
        value = 0.0
        for v in c:
            value = value * s + v
        if value > 0.0:
            lo = s
        else:
            hi = s
        if hi - lo <= ROOT_TOL:
            break
        slope = 0.0
        for v in d:
            slope = slope * s + v
        step = s - value / slope if slope != 0.0 else 0.5 * (lo + hi)
        s = step if lo < step < hi else 0.5 * (lo + hi)
    return hi


@dataclass(frozen=True)
class PeriodRecord:
    """Per-period results of the switch-exact chain (n periods, 4 channels).

    Attributes
    ----------
    t_start : ndarray (n,)
        Start time of each period, s.
    period_s : ndarray (n,)
        Length of each period, s.
    v_piezo, i_bridge, i_motional : ndarray of complex (n, 4)
        Demodulated fundamental phasors over each period, V and A.
    bus_current : ndarray (n, 4)
        Mean current each bridge drew from the bus over each period, A.
    """

    t_start: np.ndarray
    period_s: np.ndarray
    v_piezo: np.ndarray
    i_bridge: np.ndarray
    i_motional: np.ndarray
    bus_current: np.ndarray


@dataclass(frozen=True)
class Waveforms:
    """Dense samples recorded by :meth:`SwitchChain.record` (s samples, 4 channels).

    Attributes
    ----------
    t : ndarray (s,)
        Sample times, s.
    v_piezo, v_bridge, i_bridge, i_bus : ndarray (s, 4)
        Piezo voltage, bridge output voltage, primary current and bus current.
    gates : ndarray of bool (s, 4, 4)
        (a_high, a_low, b_high, b_low) of each channel.
    edges : list of (tick, channel, gate, level)
        Every gate transition at clock resolution (for the VCD).
    """

    t: np.ndarray
    v_piezo: np.ndarray
    v_bridge: np.ndarray
    i_bridge: np.ndarray
    i_bus: np.ndarray
    gates: np.ndarray
    edges: list[tuple[int, int, int, bool]]


@dataclass(frozen=True)
class EnergyBalance:
    """Energies over an interval per channel, J (arrays of shape (4,)).

    Attributes
    ----------
    bus : ndarray
        Drawn from the bus.
    piezo : ndarray
        Delivered into the piezo group's terminals.
    switch_loss, winding_loss, diode_loss : ndarray
        Conduction loss in MOSFETs, windings and body diodes.
    stored_change : ndarray
        Increase of the energy stored in the network and the piezo group.
    motional_loss : ndarray
        Dissipated in the motional resistance R1.
    """

    bus: np.ndarray
    piezo: np.ndarray
    switch_loss: np.ndarray
    winding_loss: np.ndarray
    diode_loss: np.ndarray
    stored_change: np.ndarray
    motional_loss: np.ndarray


def _gate_tuple(seg: Segment) -> tuple[bool, bool, bool, bool]:
    return (
        seg.leg_a is LegState.HIGH,
        seg.leg_a is LegState.LOW,
        seg.leg_b is LegState.HIGH,
        seg.leg_b is LegState.LOW,
    )


def idle_registers(params: Params) -> PwmRegisters:
    """All bridges off at 47.5 kHz (what the chain starts with)."""
    pwm = params.power.pwm
    n = period_counts_for(47500.0, pwm.clock_hz)
    regs = channel_settings(
        Mode.DUAL,
        Direction.FWD,
        0,
        0.0,
        n,
        dead_counts=dead_counts_for(pwm.dead_time_s, pwm.clock_hz),
    )
    off = ChannelRegisters(False, 0, 0)
    return PwmRegisters(regs.period_counts, regs.dead_counts, (off,) * N_CHANNELS)


class SwitchChain:
    """Four PWM channels, bridges and networks integrated exactly, edge to edge.

    Parameters
    ----------
    params : Params
        Parameter set.
    loads : sequence of 4 BVD tuples, optional
        (C0, R1, L1, C1) per channel; default the stator (A, B) and rotor (A', B') groups.
    registers : PwmRegisters, optional
        Initial registers; default all bridges off.
    block_periods : int
        Largest number of periods the plain-numpy reference applies at once as matrix
        powers (``USMDRIVE_JIT=0``; the compiled kernel takes any number).
    """

    def __init__(
        self,
        params: Params,
        loads: Sequence[Bvd] | None = None,
        registers: PwmRegisters | None = None,
        block_periods: int = 64,
    ) -> None:
        self.params = params
        loads = channel_loads(params) if loads is None else loads
        power = params.power
        self.circuits = tuple(
            ChannelCircuit(MatchingNetwork(power.network, tuple(b)), power) for b in loads
        )
        self.tick_s = 1.0 / power.pwm.clock_hz
        self.pwm = PwmGenerator(power.pwm.clock_hz, registers or idle_registers(params))
        self.pwm.started = False  # period 0 latches whatever is written before it runs
        self.x = np.zeros((N_CHANNELS, N_AUG))
        self.x[:, ONE] = 1.0
        self.bus_on = True
        #: the supply behind the hard switch, V (the nominal bus unless it sags)
        self.supply_v = params.power.bridge.bus_voltage_v
        self.block_periods = block_periods
        self._maps: list[PeriodMap | None] = [None] * N_CHANNELS
        self._map_keys: list[tuple | None] = [None] * N_CHANNELS
        # the installed maps stacked for the block kernel (identity where walked)
        self._stack = PeriodStack(N_CHANNELS, block_periods)
        # the registers and bus voltage every channel was last found mapped for
        self._mapped_for: PwmRegisters | None = None
        self._mapped_bus = 0.0

    @property
    def bus_voltage(self) -> float:
        """Bus voltage behind the hard switch, V (0 when the switch is open)."""
        return self.supply_v if self.bus_on else 0.0

    @property
    def time_s(self) -> float:
        """Simulated time of the chain (always at a period start), s."""
        return self.pwm.tick * self.tick_s

    def write(self, registers: PwmRegisters) -> None:
        """Write PWM registers (latched at the next period start)."""
        self.pwm.write(registers)

    def set_load(self, channel: int, bvd: Bvd) -> None:
        """Replace channel ``channel``'s BVD load (e.g. R1 raised by the contact's damping).

        The channel's state is kept; its maps are rebuilt at the next period start.
        """
        circuits = list(self.circuits)
        circuits[channel] = ChannelCircuit(
            MatchingNetwork(self.params.power.network, tuple(bvd)), self.params.power
        )
        self.circuits = tuple(circuits)
        self._map_keys[channel] = None
        self._mapped_for = None

    def set_contact_emf(self, emf: Sequence[float]) -> None:
        """Contact reaction as a voltage in each motional branch, held until changed, V."""
        values = np.asarray(emf, float)
        if values.shape != (N_CHANNELS,):
            raise UsageError("contact emf needs one value per channel")
        self.x[:, EMF] = values

    def network_state(self) -> np.ndarray:
        """Copy of the (4, 5) network state (i_L, i_m, v_c, i_1, v_1)."""
        return self.x[:, :N_STATES].copy()

    def _setting_key(self, c: int, regs: PwmRegisters) -> tuple:
        return (regs.channels[c], regs.period_counts, regs.dead_counts, self.bus_voltage)

    def _install(self, c: int, regs: PwmRegisters, pmap: PeriodMap | None) -> None:
        """Make ``pmap`` channel c's period map for ``regs`` (None: walk every period)."""
        self._maps[c] = pmap
        self._map_keys[c] = self._setting_key(c, regs)
        self._stack.install(c, pmap)
        self._mapped_for = None

    def _mapped(self, regs: PwmRegisters) -> bool:
        """Every channel has a period map for ``regs`` (no walk needed)."""
        bus_v = self.bus_voltage
        if self._mapped_for is regs and self._mapped_bus == bus_v:
            return True  # nothing installed since the same registers were found mapped
        mapped = all(
            self._maps[c] is not None and self._map_keys[c] == self._setting_key(c, regs)
            for c in range(N_CHANNELS)
        )
        if mapped:
            self._mapped_for, self._mapped_bus = regs, bus_v
        return mapped

    def _step_walked(self, regs: PwmRegisters) -> tuple[np.ndarray, np.ndarray]:
        """One period, each channel by its map where the map holds, else walked.

        A walk that finds every dead segment on one diode installs the map of that
        pattern for the periods after. Returns the phasors (4, 3) and the bus charge (4,).
        """
        phasors = np.empty((N_CHANNELS, 3), complex)
        charge = np.empty(N_CHANNELS)
        for c, circuit in enumerate(self.circuits):
            x = self.x[c]
            pmap = self._maps[c] if self._map_keys[c] == self._setting_key(c, regs) else None
            if pmap is not None and pmap.holds(x):
                x_next = pmap.phi @ x
                phasors[c] = pmap.phasor_rows @ x
            else:
                walk = circuit.walk_period(regs.channels[c], regs, self.bus_voltage, x)
                x_next, phasors[c] = walk.x, walk.phasors
                if walk.signs is not None:
                    pmap = circuit.period_map(regs.channels[c], regs, self.bus_voltage, walk.signs)
                    # composed from the start state the walk was run from: the map is
                    # that walk (to rounding), so the periods after can use it
                    self._install(c, regs, pmap)
                elif pmap is not None or self._map_keys[c] != self._setting_key(c, regs):
                    self._install(c, regs, None)
            charge[c] = x_next[QBUS] - x[QBUS]
            self.x[c] = x_next
        return phasors, charge

    def advance(self, n_periods: int) -> PeriodRecord:
        """Simulate ``n_periods`` whole PWM periods (shadow registers latched at each start).

        Returns
        -------
        PeriodRecord
            Demodulated fundamentals and mean bus current of every period.
        """
        if n_periods < 1:
            raise UsageError(f"n_periods must be >= 1, got {n_periods}")
        # a pending write is latched at the next period start, so while one is pending the
        # chain steps single periods; otherwise as many as the maps hold for
        t0 = self.time_s
        phasors = np.empty((n_periods, N_CHANNELS, 3), complex)
        bus = np.empty((n_periods, N_CHANNELS))
        period_list = np.empty(n_periods)
        done = 0
        while done < n_periods:
            regs = self.pwm.begin_period()
            period_s = regs.period_counts * self.tick_s
            pending = self.pwm.shadow is not regs
            k_len = 1 if pending else n_periods - done
            taken = 0
            if self._mapped(regs):
                taken = self._stack.advance(self.x, k_len, period_s, phasors, bus, done)
            if taken == 0:
                phasors[done], charge = self._step_walked(regs)
                bus[done] = charge / period_s
                taken = 1
            period_list[done : done + taken] = period_s
            self.pwm.end_periods(taken)
            done += taken
        t_start = np.empty(n_periods)
        t_start[0] = 0.0
        np.cumsum(period_list[:-1], out=t_start[1:])
        t_start += t0
        return PeriodRecord(
            t_start, period_list, phasors[:, :, 0], phasors[:, :, 1], phasors[:, :, 2], bus
        )

    def _walk(
        self, visit: Callable[[int, Segment, Topology, float, float, np.ndarray], None]
    ) -> PwmRegisters:
        """Walk one period, calling ``visit(c, seg, topo, t0, t1, x_start)`` per piece."""
        regs = self.pwm.begin_period()
        for c, circuit in enumerate(self.circuits):

            def piece(
                seg: Segment, topo: Topology, t0: float, t1: float, x: np.ndarray, c: int = c
            ) -> None:
                visit(c, seg, topo, t0, t1, x)

            walk = circuit.walk_period(regs.channels[c], regs, self.bus_voltage, self.x[c], piece)
            self.x[c] = walk.x
        self.pwm.end_period()
        return regs

    def record(self, n_periods: int, stride_ticks: int = 1) -> Waveforms:
        """Simulate ``n_periods`` periods recording dense exact samples.

        Parameters
        ----------
        n_periods : int
            Periods to record.
        stride_ticks : int
            Sample every ``stride_ticks`` clock ticks (on the global tick grid).
        """
        if stride_ticks < 1:
            raise UsageError("stride_ticks must be >= 1")
        times: list[np.ndarray] = []
        columns: dict[int, list[list[np.ndarray]]] = {
            c: [[], [], [], [], []] for c in range(N_CHANNELS)
        }
        edges: list[tuple[int, int, int, bool]] = []
        last_gates: dict[int, tuple[bool, ...]] = {}
        ron = self.params.power.bridge.on_resistance_ohm

        for _ in range(n_periods):
            period_tick = self.pwm.period_start

            def visit(
                c: int,
                seg: Segment,
                topo: Topology,
                t0: float,
                t1: float,
                x: np.ndarray,
                period_tick: int = period_tick,
            ) -> None:
                gates = _gate_tuple(seg)
                before = last_gates.get(c)
                for g in range(4):
                    if before is None or before[g] != gates[g]:
                        edges.append((period_tick + seg.start, c, g, gates[g]))
                last_gates[c] = gates
                start = period_tick + t0
                first = math.ceil(start / stride_ticks) * stride_ticks
                ticks = np.arange(first, period_tick + t1, stride_ticks)
                if ticks.size == 0:
                    return
                states = self.circuits[c].samples(topo, x, ticks - start)  # (s, 9)
                cols = columns[c]
                if c == 0:
                    times.append(ticks * self.tick_s)
                cols[0].append(states[:, VC])
                if isinstance(topo, FloatingBridge):
                    cols[1].append(states[:, VC] / self.circuits[c].turns)  # node follows
                else:
                    cols[1].append(topo.source_v - ron * topo.switches_on * states[:, IL])
                cols[2].append(states[:, IL])
                cols[3].append(topo.bus_sign * states[:, IL])
                cols[4].append(np.repeat([gates], ticks.size, axis=0))

            self._walk(visit)

        def stack(j: int) -> np.ndarray:
            return np.stack([np.concatenate(columns[c][j]) for c in range(N_CHANNELS)], axis=1)

        # channels share the tick grid but not segment cuts: each column is complete per
        # channel, so concatenation yields equal lengths.
        return Waveforms(
            np.concatenate(times),
            stack(0),
            stack(1),
            stack(2),
            stack(3),
            np.stack([np.concatenate(columns[c][4]) for c in range(N_CHANNELS)], axis=1),
            edges,
        )

    def energy_balance(self, n_periods: int) -> EnergyBalance:
        """Simulate ``n_periods`` periods accounting every energy exactly per channel.

        Quadratic integrals over each piece use ``integral expm(M^T s) Q expm(M s) ds``
        (Van Loan); the linear ones come from the accumulator states.
        """
        net = self.circuits[0].network.network
        ron = self.params.power.bridge.on_resistance_ohm
        out = {k: np.zeros(N_CHANNELS) for k in ("piezo", "switch", "winding", "motional")}
        x_begin = self.x.copy()
        stored_begin = np.array(
            [c.network.stored_energy(self.x[k]) for k, c in enumerate(self.circuits)]
        )

        grams: dict[tuple, np.ndarray] = {}

        def quad(
            c: int, topo: Topology, length: float, name: str, q: np.ndarray, x: np.ndarray
        ) -> float:
            key = (c, topo, length, name)
            w = grams.get(key)
            if w is None:
                m = self.circuits[c].generator(topo)
                big = np.zeros((2 * N_AUG, 2 * N_AUG))
                big[:N_AUG, :N_AUG] = -m.T
                big[:N_AUG, N_AUG:] = q
                big[N_AUG:, N_AUG:] = m
                f = expm(big.astype(complex) * length * self.tick_s).real
                w = f[N_AUG:, N_AUG:].T @ f[:N_AUG, N_AUG:]
                grams[key] = w
            return float(x @ w @ x)

        def forms(c: int, topo: Topology) -> dict[str, np.ndarray]:
            n_t = net.turns_ratio
            r1 = self.circuits[c].network.bvd[1]
            e_il = np.zeros(N_AUG)
            e_il[IL] = 1.0
            piezo = np.zeros((N_AUG, N_AUG))
            piezo[VC, IL] = piezo[IL, VC] = 0.5 / n_t
            piezo[VC, IM] = piezo[IM, VC] = -0.5 / n_t
            mot = np.zeros((N_AUG, N_AUG))
            mot[I1, I1] = r1
            return {
                "piezo": piezo,
                "switch": ron * topo.switches_on * np.outer(e_il, e_il),
                "winding": net.winding_resistance_ohm * np.outer(e_il, e_il),
                "motional": mot,
            }

        def visit(
            c: int, seg: Segment, topo: Topology, t0: float, t1: float, x: np.ndarray
        ) -> None:
            for name, q in forms(c, topo).items():
                out[name][c] += quad(c, topo, t1 - t0, name, q, x)

        for _ in range(n_periods):
            self._walk(visit)
        stored_end = np.array(
            [c.network.stored_energy(self.x[k]) for k, c in enumerate(self.circuits)]
        )
        dq = self.x[:, QBUS] - x_begin[:, QBUS]
        dd = self.x[:, QDIODE] - x_begin[:, QDIODE]
        return EnergyBalance(
            self.bus_voltage * dq,
            out["piezo"],
            out["switch"],
            out["winding"],
            self.params.power.bridge.diode_drop_v * dd,
            stored_end - stored_begin,
            out["motional"],
        )

