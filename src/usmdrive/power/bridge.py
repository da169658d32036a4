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
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from usmdrive import jit
from usmdrive.params.power import BridgeParams
from usmdrive.power.envelope_kernels import bridge_pieces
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


#: period lengths whose Fourier tables are kept (a frequency sweep visits many)
SPIN_CACHE = 32


@functools.lru_cache(maxsize=SPIN_CACHE)
def _spin_table(period_counts: int, orders: tuple[int, ...]) -> np.ndarray:
    """``e^{-j k 2π s / N}`` for every count ``s = 0 .. N`` (rows) and order k (columns).

    A layout's Fourier weights are differences of its rows at the pieces' edges; the
    table depends on the period only, so a ramp through many widths builds it once.
    Read-only: layouts share it.
    """
    edges = (2.0 * np.pi / period_counts) * np.arange(period_counts + 1, dtype=float)
    table = np.exp(-1j * np.outer(edges, np.asarray(orders, dtype=int)))
    table.flags.writeable = False
    return table


def _pieces_by_segments(channel: ChannelRegisters, regs: PwmRegisters, bus_v: float,
                        diode_v: float, spin: np.ndarray,
                        orders: np.ndarray) -> tuple[np.ndarray, ...]:
    """A layout's pieces from the bridge's segments (the reference of
    :func:`usmdrive.power.envelope_kernels.bridge_pieces`, which documents it)."""
    # one entry per segment, then the dead ones are expanded into single ticks: a
    # period has a few segments but some 40 dead ticks
    seg_start: list[int] = []
    seg_length: list[int] = []
    seg_dead: list[bool] = []
    levels: list[tuple[float, float, float, float]] = []
    for seg in bridge_segments(channel, regs):
        pos, neg = _topologies(seg.leg_a, seg.leg_b, bus_v, diode_v)
        seg_start.append(seg.start)
        seg_length.append(seg.length)
        seg_dead.append(neg is not None)
        neg = pos if neg is None else neg
        levels.append((pos.source_v, neg.source_v, float(pos.bus_sign), float(neg.bus_sign)))
    return _layout_pieces(np.array(seg_start, np.int64), np.array(seg_length, np.int64),
                          np.array(seg_dead, np.bool_), np.array(levels, float).reshape(-1, 4),
                          spin, orders)


def _layout_pieces(seg_start: np.ndarray, seg_length: np.ndarray, seg_dead: np.ndarray,
                   levels: np.ndarray, spin: np.ndarray,
                   orders: np.ndarray) -> tuple[np.ndarray, ...]:
    """A layout's pieces from its segments, by numpy (the reference of
    :func:`usmdrive.power.envelope_kernels.layout_pieces`, which documents them)."""
    pieces = np.where(seg_dead, seg_length, 1)  # pieces each segment becomes
    owner = np.repeat(np.arange(len(seg_length)), pieces)
    first = np.cumsum(pieces) - pieces  # index of each segment's first piece
    within = np.arange(len(owner)) - first[owner]  # tick of a piece within its segment
    piece_dead = seg_dead[owner]
    start = seg_start[owner] + within
    length = np.where(piece_dead, 1, seg_length[owner])
    # the pieces tile the period, so each one ends where the next begins
    edges = np.append(start, spin.shape[0] - 1)
    weight = (spin[edges[:-1]] - spin[edges[1:]]) / (1j * np.pi * orders)
    return (weight, levels[owner], np.flatnonzero(piece_dead), length.astype(float),
            start.astype(float))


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
    length : ndarray of float
        Each piece's length, clock ticks.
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
    length: np.ndarray = field(default_factory=lambda: np.zeros(0))
    start: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @classmethod
    def build(cls, channel: ChannelRegisters, regs: PwmRegisters, bridge: BridgeParams,
              bus_v: float, orders: Sequence[int] = (1,)) -> BridgeLayout:
        """Layout of one bridge for its registers, the bus voltage (V) and harmonic orders."""
        n = regs.period_counts
        ks = np.asarray(orders, dtype=np.int64)
        spin = _spin_table(n, tuple(ks.tolist()))
        if jit.enabled():
            # plain bool, int and float: one compiled signature
            weight, table, dead_pieces, length, start = bridge_pieces(
                bool(channel.enabled), int(channel.rise_a), int(channel.rise_b), int(n),
                int(regs.dead_counts), float(bus_v), float(bridge.diode_drop_v), spin, ks
            )
        else:
            weight, table, dead_pieces, length, start = _pieces_by_segments(
                channel, regs, bus_v, bridge.diode_drop_v, spin, ks
            )
        theta = (2.0 * np.pi / n) * start[dead_pieces]
        return cls(ks, weight, table[:, 0].copy(), table[:, 1].copy(), table[:, 2].copy(),
                   table[:, 3].copy(), dead_pieces, theta, length, start)

    def spectrum(self, current_at: CurrentWave) -> BridgeSpectrum:
        """The spectrum with each dead tick's diodes set by the sign of the bridge current.

        Parameters
        ----------
        current_at : callable
            The smooth bridge current, A, against the drive phase theta (rad).
        """
        if len(self.dead_pieces):
            return self.spectrum_by_sign(current_at(self.dead_theta))
        return self.spectrum_of(self.source_pos, self.bus_pos)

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

