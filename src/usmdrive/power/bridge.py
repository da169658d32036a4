"""Full-bridge inverter on the 12 V bus: switch states, body diodes, bus current.

A leg's output is the bus (high switch on), ground (low switch on) or, during dead time,
whatever its body diodes make of the current: current flowing out of the leg node is
carried by the low-side diode (node at ``-V_d``), current flowing in by the high-side
diode (node at ``V_bus + V_d``, returning charge to the bus). With both legs combined the
bridge is, over one segment, the affine source ``v_br = u0 - R_on n_sw i`` feeding the
network current ``i`` (out of leg a, back into leg b), and it draws ``s_bus i`` from the bus.
Over a dead segment the diodes follow the current sign, decided clock tick by clock tick
(the envelope evaluates its current waveform, fundamental plus harmonics, at the ticks).
A body diode that turns off at zero current with the node left floating (no capacitance
in the model) is not represented: the current commutates to the other diode.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from usmdrive.params.power import BridgeParams
from usmdrive.power.pwm import ChannelRegisters, LegState, PwmRegisters, Segment, bridge_segments


@dataclass(frozen=True)
class BridgeTopology:
    """The bridge's electrical state over one segment.

    Attributes
    ----------
    source_v : float
        Open-circuit bridge output ``u0`` (leg a level minus leg b level), V.
    switches_on : int
        Legs conducting through a switch (each adds ``R_on`` to the loop), 0..2.
    bus_sign : int
        Bus current is ``bus_sign * i``: +1, 0 or -1.
    diode_sign : int
        Diode loss is ``V_d * diode_sign * i`` (>= 0 by construction): conducting
        diodes times the current sign.
    """

    source_v: float
    switches_on: int
    bus_sign: int
    diode_sign: int


def _leg(state: LegState, current_out_positive: bool, bus_v: float,
         diode_v: float) -> tuple[float, int, int, int]:
    """(level V, switch on, bus connected, diode conducting) of one leg."""
    if state is LegState.HIGH:
        return bus_v, 1, 1, 0
    if state is LegState.LOW:
        return 0.0, 1, 0, 0
    if current_out_positive:  # low-side diode carries the current out of the node
        return -diode_v, 0, 0, 1
    return bus_v + diode_v, 0, 1, 1  # high-side diode returns it to the bus


def topology(segment: Segment, current_positive: bool, bus_v: float,
             diode_v: float) -> BridgeTopology:
    """Resolve a segment's gate states and the network current sign into a topology.

    Parameters
    ----------
    segment : Segment
        Gate states of both legs.
    current_positive : bool
        Sign of the network current (out of leg a) at the segment start.
    bus_v, diode_v : float
        Bus voltage and body-diode drop, V.
    """
    la, sa, ha, da = _leg(segment.leg_a, current_positive, bus_v, diode_v)
    lb, sb, hb, db = _leg(segment.leg_b, not current_positive, bus_v, diode_v)
    sign = 1 if current_positive else -1
    return BridgeTopology(la - lb, sa + sb, ha - hb, (da + db) * sign)


@functools.lru_cache(maxsize=256)
def _topologies(leg_a: LegState, leg_b: LegState, bus_v: float,
                diode_v: float) -> tuple[BridgeTopology, BridgeTopology | None]:
    """A segment's topology with the current positive, and negative where a leg is dead
    (None where the current's sign does not matter); cached, as a period has few kinds."""
    seg = Segment(0, 1, leg_a, leg_b)
    pos = topology(seg, True, bus_v, diode_v)
    return pos, (topology(seg, False, bus_v, diode_v) if has_dead_leg(seg) else None)


def has_dead_leg(segment: Segment) -> bool:
    """True when the segment's topology depends on the current sign."""
    return LegState.DEAD in (segment.leg_a, segment.leg_b)


@dataclass(frozen=True)
class BridgeSpectrum:
    """Harmonic view of one bridge over a period.

    Attributes
    ----------
    orders : ndarray of int
        Harmonic orders k (1 = fundamental).
    voltage : ndarray of complex
        Phasors of the bridge output's harmonics (ideal levels, diodes by current sign), V.
    bus_switching : complex
        Phasor of the fundamental of the bus-connection function ``s_bus(t)``, 1.
    levels : ndarray of float, optional
        The bridge's level over each piece of its layout, diodes decided, V (the
        waveform itself, for the network's response to more than its harmonics).
    layout : BridgeLayout, optional
        The pieces ``levels`` belongs to.
    """

    orders: np.ndarray
    voltage: np.ndarray
    bus_switching: complex
    levels: np.ndarray | None = field(default=None, compare=False)
    layout: BridgeLayout | None = field(default=None, compare=False)

    @property
    def fundamental(self) -> complex:
        """Fundamental phasor of the bridge output, V."""
        return complex(self.voltage[0])


CurrentWave = Callable[[np.ndarray], np.ndarray]

#: sign-and-current passes of the dead-time current integration
DEAD_TIME_PASSES = 8


def sinusoid(current: complex) -> CurrentWave:
    """The current wave ``Re(I e^{j theta})`` of a phasor."""
    return lambda theta: (current * np.exp(1j * theta)).real


@dataclass(frozen=True)
class BridgeLayout:
    """What a bridge's spectrum needs that does not depend on its current.

    The pieces of one period (whole segments where no leg is dead, single clock ticks
    where one is), each with its source level and bus sign for either current sign, and
    their Fourier weights. Built once per register set and bus voltage; a spectrum is
    then the current's signs at the dead ticks and two dot products.

    Attributes
    ----------
    orders : ndarray of int
        Harmonic orders k.
    weight : ndarray of complex, shape (pieces, orders)
        ``(2/T) ∫ e^{-j k θ} dθ`` over each piece.
    source_pos, source_neg : ndarray of float
        Each piece's bridge level with the current positive / negative, V.
    bus_pos, bus_neg : ndarray of float
        Each piece's bus connection sign with the current positive / negative.
    dead_pieces : ndarray of int
        Indices of the pieces whose topology follows the current sign.
    dead_theta : ndarray of float
        Drive phase at the start of each of those pieces, rad.
    dead_runs : tuple of (int, int)
        Each dead segment as (first index into ``dead_pieces``, number of ticks).
    length : ndarray of float
        Each piece's length, clock ticks.
    turn_start, turn_end : ndarray of complex
        ``e^{jθ}`` at each piece's start and end.
    start : ndarray of float
        Each piece's first clock tick within the period.
    """

    orders: np.ndarray
    weight: np.ndarray
    source_pos: np.ndarray
    source_neg: np.ndarray
    bus_pos: np.ndarray
    bus_neg: np.ndarray
    dead_pieces: np.ndarray
    dead_theta: np.ndarray
    dead_runs: tuple[tuple[int, int], ...] = ()
    length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    turn_start: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    turn_end: np.ndarray = field(default_factory=lambda: np.zeros(0, complex))
    start: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def build(cls, channel: ChannelRegisters, regs: PwmRegisters, bridge: BridgeParams,
              bus_v: float, orders: Sequence[int] = (1,)) -> BridgeLayout:
        """Layout of one bridge for its registers, the bus voltage (V) and harmonic orders."""
        n = regs.period_counts
        ks = np.asarray(orders, dtype=int)
        # Plain lists while walking the segments: a few dozen pieces with long dead runs,
        # where per-segment numpy calls would cost more than the arithmetic.
        start: list[int] = []
        length: list[int] = []
        source_pos: list[float] = []
        source_neg: list[float] = []
        bus_pos: list[float] = []
        bus_neg: list[float] = []
        dead: list[int] = []
        runs: list[tuple[int, int]] = []
        for seg in bridge_segments(channel, regs):
            pos, neg = _topologies(seg.leg_a, seg.leg_b, bus_v, bridge.diode_drop_v)
            if neg is not None:
                pieces = seg.length
                runs.append((len(dead), pieces))
                dead.extend(range(len(start), len(start) + pieces))
                start.extend(range(seg.start, seg.start + pieces))
                length.extend([1] * pieces)
            else:
                neg = pos
                pieces = 1
                start.append(seg.start)
                length.append(seg.length)
            source_pos.extend([pos.source_v] * pieces)
            source_neg.extend([neg.source_v] * pieces)
            bus_pos.extend([float(pos.bus_sign)] * pieces)
            bus_neg.extend([float(neg.bus_sign)] * pieces)
        # the pieces tile the period, so each one ends where the next begins: one set of
        # phasors at the piece boundaries serves both ends
        edges = (2.0 * np.pi / n) * np.append(np.array(start, float), float(n))
        turn = np.exp(1j * edges)
        spin = np.exp(-1j * np.outer(edges, ks))
        weight = (spin[:-1] - spin[1:]) / (1j * np.pi * ks)
        a = edges[:-1]
        dead_pieces = np.array(dead, int)
        return cls(ks, weight, np.array(source_pos), np.array(source_neg), np.array(bus_pos),
                   np.array(bus_neg), dead_pieces, a[dead_pieces], tuple(runs),
                   np.array(length, float), turn[:-1], turn[1:], np.array(start, float))

    def spectrum(self, current_at: CurrentWave, back_emf: complex | None = None,
                 amps_per_volt_tick: float = 0.0) -> BridgeSpectrum:
        """The spectrum with the dead ticks' diodes set by the bridge current.

        Parameters
        ----------
        current_at : callable
            The smooth bridge current, A, against the drive phase theta (rad).
        back_emf : complex, optional
            Phasor of the voltage behind the loop inductance (the transformer primary),
            V. Given, the current inside each dead segment is integrated tick by tick
            from ``current_at`` at the segment's start, as the switch-exact chain does:
            a small current the clamping diode drives to zero inside the dead time then
            chatters about zero, the diodes alternating so that the bridge holds the
            back voltage (within the two diode levels). Without it each dead tick takes
            the sign of ``current_at`` there.
        amps_per_volt_tick : float
            One clock tick over the loop inductance, A/V (used with ``back_emf``).
        """
        source = self.source_pos
        bus = self.bus_pos
        if len(self.dead_pieces):
            source = source.copy()
            bus = bus.copy()
            if back_emf is None:
                return self.spectrum_by_sign(current_at(self.dead_theta))
            else:
                self._dead_time_current(source, bus, current_at, back_emf, amps_per_volt_tick)
        volts = source @ self.weight
        return BridgeSpectrum(self.orders, volts, complex(bus @ self.weight[:, 0]), source, self)

    def spectrum_by_sign(self, current: np.ndarray) -> BridgeSpectrum:
        """The spectrum with each dead tick's diodes set by the sign of ``current`` (A)
        there (one value per entry of ``dead_pieces``)."""
        source = self.source_pos
        bus = self.bus_pos
        if len(self.dead_pieces):
            negative = self.dead_pieces[current < 0.0]
            source = source.copy()
            bus = bus.copy()
            source[negative] = self.source_neg[negative]
            bus[negative] = self.bus_neg[negative]
        return self.spectrum_of(source, bus)

    def spectrum_of(self, levels: np.ndarray, bus: np.ndarray) -> BridgeSpectrum:
        """The spectrum of given levels (V) and bus signs per piece (diodes decided)."""
        return BridgeSpectrum(self.orders, levels @ self.weight, complex(bus @ self.weight[:, 0]),
                              levels, self)

    def _dead_time_current(self, source: np.ndarray, bus: np.ndarray, current_at: CurrentWave,
                           back_emf: complex, amps_per_volt_tick: float) -> None:
        """Set the dead pieces' levels and bus signs in place (see :meth:`spectrum`).

        The loop current is integrated over the period piece by piece,
        ``L di/dt = v_bridge - e``, with ``e`` the back voltage's sinusoid. Inside a dead
        segment the diode that conducts follows the current's sign at each tick, as in
        the switch-exact chain; once the current has crossed zero there it chatters
        about zero, the two diodes sharing the ticks so that the bridge holds ``e``
        (clipped to the two diode levels). The current at the period start is fixed by
        a zero mean (a symmetric pattern drives no DC into the transformer), which the
        diode decisions move, so the period is walked a few times (first from the
        smooth current's value).
        """
        tpr = float(self.length.sum()) / (2.0 * math.pi)  # clock ticks per radian
        delta = self.turn_end - self.turn_start
        # ∫ e over each piece (V·ticks), and the piece's mean of ∫ e from its start (V·ticks)
        e_int = tpr * (back_emf * delta / 1j).real
        e_inner = tpr * (back_emf * (-delta * tpr / self.length + 1j * self.turn_start)).real
        kappa = amps_per_volt_tick
        level = self.source_pos.copy()
        share = np.zeros(len(level))  # part of each piece on the negative-current diodes
        rise = kappa * (level * self.length - e_int)
        # Dead runs are a few ticks each: plain floats walk them faster than numpy would.
        runs = []
        done = 0
        for j, count in self.dead_runs:
            p0 = int(self.dead_pieces[j])
            runs.append((p0, count, float(rise[done:p0].sum()),
                         e_int[p0:p0 + count].tolist(),
                         self.source_pos[p0:p0 + count].tolist(),
                         self.source_neg[p0:p0 + count].tolist()))
            done = p0 + count
        dead = self.dead_pieces
        i_start = float(current_at(np.zeros(1))[0])
        decided: list[tuple[bool, int]] | None = None
        for _ in range(DEAD_TIME_PASSES):
            current = i_start
            decisions: list[tuple[bool, int]] = []
            for p0, count, gap, e, low, high in runs:
                current += gap
                positive = current >= 0.0
                crossed = count
                for t in range(count):
                    if (current < 0.0) if positive else (current >= 0.0):
                        crossed = t
                        break
                    held = low[t] if positive else high[t]
                    level[p0 + t] = held
                    share[p0 + t] = 0.0 if positive else 1.0
                    current += kappa * (held - e[t])
                for t in range(crossed, count):
                    # chattering about zero: the bridge holds e within the diode levels
                    lo, hi = low[t], high[t]
                    held = min(max(e[t], lo), hi)
                    level[p0 + t] = held
                    share[p0 + t] = (held - lo) / (hi - lo) if hi != lo else 0.0
                    current += kappa * (held - e[t])
                decisions.append((positive, crossed))
            rise[dead] = kappa * (level[dead] - e_int[dead])
            starts = np.concatenate(([0.0], np.cumsum(rise)[:-1]))
            inner = kappa * (0.5 * level * self.length - e_inner)
            mean = float(((starts + inner) * self.length).sum()) / float(self.length.sum())
            i_start = -mean
            # the same diodes conducting for the same ticks: a further pass changes nothing
            # but the chattering ticks' levels, which follow e and not the offset
            if decisions == decided:
                break
            decided = decisions
        source[dead] = level[dead]
        bus[dead] = self.bus_pos[dead] + share[dead] * (self.bus_neg[dead] - self.bus_pos[dead])
