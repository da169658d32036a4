"""Switch-exact fidelity: PWM edges at clock resolution, exact integration between edges.

Between two gate edges each channel's circuit (bridge topology + network + BVD load) is
linear and time-invariant, so a segment of ``m`` clock counts is the exact map
``x -> expm(M m dt) x`` of the augmented state below, cached per topology and length.
For fixed registers and diode states a whole PWM period is one affine map (composed once,
cached); consecutive periods are applied as cached matrix powers, vectorised over the four
channels (they are independent: the bus is stiff). Intermediate samples are only computed
when waveforms are recorded.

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
from collections.abc import Sequence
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

ONE, EMF, QBUS, QDIODE = 5, 6, 7, 8
N_AUG = 9
#: period maps kept per channel before the cache is flushed (a ramp visits many widths)
MAX_CACHED_PATTERNS = 2048
#: a current this small (A) is "zero" when checking that the assumed diode state held
SIGN_TOLERANCE_A = 1e-9
#: segments up to 2**MAX_SEGMENT_BITS - 1 clock counts (period counter N < 16384)
MAX_SEGMENT_BITS = 14


def diode_pieces(channel: ChannelRegisters, regs: PwmRegisters) -> tuple[Segment, ...]:
    """The period's segments with every dead segment cut into single clock ticks.

    Each piece's diodes follow the current sign at its start, so a current crossing zero
    during a dead time commutates to the other diode within one tick (10 ns at 100 MHz).
    """
    out: list[Segment] = []
    for seg in bridge_segments(channel, regs):
        if has_dead_leg(seg):
            out.extend(Segment(seg.start + k, 1, seg.leg_a, seg.leg_b)
                       for k in range(seg.length))
        else:
            out.append(seg)
    return tuple(out)


@dataclass(frozen=True)
class PeriodMap:
    """One channel's PWM period as an affine map of the augmented state.

    Attributes
    ----------
    phi : ndarray (9, 9)
        State at the period end from the state at its start.
    phasor_rows : ndarray of complex (3, 9)
        Fundamental phasors of v_c, i_L and i_1 over the period from the start state.
    sign_rows : ndarray (n_dead, 9)
        i_L at the start of each dead segment from the start state.
    signs : tuple of bool
        Current sign (>= 0) assumed at each dead segment.
    """

    phi: np.ndarray
    phasor_rows: np.ndarray
    sign_rows: np.ndarray
    signs: tuple[bool, ...]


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
        self._segment_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._pattern_cache: dict[tuple, PeriodMap] = {}
        self._tick_powers: dict[tuple, np.ndarray] = {}
        self._binary_powers: dict[tuple, list[np.ndarray]] = {}

    def generator(self, topo: BridgeTopology) -> np.ndarray:
        """Augmented 9x9 state matrix of a topology, 1/s."""
        loop_r = self.network.network.winding_resistance_ohm + \
            topo.switches_on * self.bridge.on_resistance_ohm
        a, b_u, b_e = self.network.state_matrices(loop_r)
        m = np.zeros((N_AUG, N_AUG))
        m[:N_STATES, :N_STATES] = a
        m[:N_STATES, ONE] = b_u * topo.source_v
        m[:N_STATES, EMF] = b_e
        m[QBUS, IL] = topo.bus_sign
        m[QDIODE, IL] = topo.diode_sign
        return m

    def segment_map(self, topo: BridgeTopology, length: int,
                    period_counts: int) -> tuple[np.ndarray, np.ndarray]:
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

    def _block_power(self, topo: BridgeTopology, period_counts: int, length: int) -> np.ndarray:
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

    def tick_powers(self, topo: BridgeTopology, count: int) -> np.ndarray:
        """``expm(M k dt)`` for k = 0..count-1, stacked (for dense waveform samples)."""
        have = self._tick_powers.get(topo)
        if have is None or len(have) < count:
            step = expm(self.generator(topo).astype(complex) * self.tick_s).real
            out = np.empty((count, N_AUG, N_AUG))
            out[0] = np.eye(N_AUG)
            for k in range(1, count):
                out[k] = step @ out[k - 1]
            self._tick_powers[topo] = out
            have = out
        return have[:count]

    def resolve(self, seg: Segment, x: np.ndarray, bus_v: float) -> tuple[BridgeTopology, bool]:
        """Topology of a segment entered in state ``x`` (diodes by the sign of i_L)."""
        positive = bool(x[IL] >= 0.0)
        return topology(seg, positive, bus_v, self.bridge.diode_drop_v), positive

    def decide_signs(self, channel: ChannelRegisters, regs: PwmRegisters, bus_v: float,
                     x0: np.ndarray) -> tuple[bool, ...]:
        """Diode states of a period started in ``x0``, segment by segment."""
        x = x0.copy()
        signs = []
        for seg in diode_pieces(channel, regs):
            topo, positive = self.resolve(seg, x, bus_v)
            if has_dead_leg(seg):
                signs.append(positive)
            e, _ = self.segment_map(topo, seg.length, regs.period_counts)
            x = e @ x
        return tuple(signs)

    def period_map(self, channel: ChannelRegisters, regs: PwmRegisters, bus_v: float,
                   signs: tuple[bool, ...]) -> PeriodMap:
        """Compose (or fetch) the affine period map for given diode states."""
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
        sign_rows = []
        pick = [VC, IL, I1]
        k_dead = 0
        for seg in diode_pieces(channel, regs):
            positive = True
            if has_dead_leg(seg):
                positive = signs[k_dead]
                k_dead += 1
                sign_rows.append(prefix[IL].copy())
            topo = topology(seg, positive, bus_v, self.bridge.diode_drop_v)
            e, f = self.segment_map(topo, seg.length, n)
            rows += cmath.exp(-2j * math.pi * seg.start / n) * (f[pick] @ prefix)
            prefix = e @ prefix
        rows *= 2.0 / (n * self.tick_s)
        pmap = PeriodMap(prefix, rows, np.array(sign_rows).reshape(-1, N_AUG), signs)
        self._pattern_cache[key] = pmap
        return pmap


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
    return (seg.leg_a is LegState.HIGH, seg.leg_a is LegState.LOW,
            seg.leg_b is LegState.HIGH, seg.leg_b is LegState.LOW)


def idle_registers(params: Params) -> PwmRegisters:
    """All bridges off at 47.5 kHz (what the chain starts with)."""
    pwm = params.power.pwm
    n = period_counts_for(47500.0, pwm.clock_hz)
    regs = channel_settings(Mode.DUAL, Direction.FWD, 0, 0.0, n,
                            dead_counts=dead_counts_for(pwm.dead_time_s, pwm.clock_hz))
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
        Largest number of periods applied at once as matrix powers.
    """

    def __init__(self, params: Params, loads: Sequence[Bvd] | None = None,
                 registers: PwmRegisters | None = None, block_periods: int = 64) -> None:
        self.params = params
        loads = channel_loads(params) if loads is None else loads
        power = params.power
        self.circuits = tuple(ChannelCircuit(MatchingNetwork(power.network, tuple(b)), power)
                              for b in loads)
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
        # per-channel maps stacked for vectorised application (rebuilt when one changes)
        self._powers = np.zeros((N_CHANNELS, block_periods + 1, N_AUG, N_AUG))
        self._powers_built = [False] * N_CHANNELS
        self._single = np.zeros((N_CHANNELS, N_AUG + 3, N_AUG), complex)
        self._phasor_rows = np.zeros((N_CHANNELS, 3, N_AUG), complex)
        self._sign_rows = np.zeros((N_CHANNELS, 0, N_AUG))
        self._signs = np.zeros((N_CHANNELS, 0), bool)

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

    def _decide(self, c: int, regs: PwmRegisters) -> None:
        """(Re)build channel c's period map with diodes decided from its present state."""
        circuit = self.circuits[c]
        ch = regs.channels[c]
        signs = circuit.decide_signs(ch, regs, self.bus_voltage, self.x[c])
        pmap = circuit.period_map(ch, regs, self.bus_voltage, signs)
        self._maps[c] = pmap
        self._map_keys[c] = self._setting_key(c, regs)
        pw = self._powers[c]
        pw[0] = np.eye(N_AUG)
        pw[1] = pmap.phi
        self._powers_built[c] = False  # higher powers only when a block needs them
        self._phasor_rows[c] = pmap.phasor_rows
        n_dead = max(len(m.signs) for m in self._maps if m is not None)
        rows = np.zeros((N_CHANNELS, n_dead, N_AUG))
        signs_arr = np.ones((N_CHANNELS, n_dead), bool)
        for k, m in enumerate(self._maps):
            if m is not None and m.signs:
                rows[k, : len(m.signs)] = m.sign_rows
                signs_arr[k, : len(m.signs)] = m.signs
        self._sign_rows, self._signs = rows, signs_arr
        # one stacked complex map for single-period calls: next state, phasors, diode checks
        self._single = np.concatenate(
            [np.stack([m.phi if m is not None else np.eye(N_AUG) for m in self._maps]),
             self._phasor_rows, rows], axis=1).astype(complex)

    def _build_powers(self) -> None:
        for c in range(N_CHANNELS):
            if not self._powers_built[c]:
                pw = self._powers[c]
                for k in range(2, self.block_periods + 1):
                    pw[k] = pw[1] @ pw[k - 1]
                self._powers_built[c] = True

    def _advance_one(self) -> PeriodRecord | None:
        """One period with the cached map (None when the map must be rebuilt first)."""
        regs = self.pwm.begin_period()
        keys = self._map_keys
        if any(keys[c] != self._setting_key(c, regs) for c in range(N_CHANNELS)):
            return None
        out = np.einsum("cij,cj->ci", self._single, self.x)
        if self._signs.shape[1]:
            currents = out[:, N_AUG + 3:].real
            wrong = ((currents >= 0.0) != self._signs) & (np.abs(currents) > SIGN_TOLERANCE_A)
            if wrong.any():
                return None
        period_s = regs.period_counts * self.tick_s
        t0 = self.time_s
        x_next = out[:, :N_AUG].real
        bus = (x_next[:, QBUS] - self.x[:, QBUS]) / period_s
        self.x = x_next
        self.pwm.end_periods(1)
        phasors = out[:, N_AUG:N_AUG + 3]
        return PeriodRecord(np.array([t0]), np.array([period_s]), phasors[None, :, 0],
                            phasors[None, :, 1], phasors[None, :, 2], bus[None, :])

    def advance(self, n_periods: int) -> PeriodRecord:
        """Simulate ``n_periods`` whole PWM periods (shadow registers latched at each start).

        Returns
        -------
        PeriodRecord
            Demodulated fundamentals and mean bus current of every period.
        """
        if n_periods < 1:
            raise UsageError(f"n_periods must be >= 1, got {n_periods}")
        if n_periods == 1:
            fast = self._advance_one()
            if fast is not None:
                return fast
        # a pending write is latched at the next period start, so while one is pending the
        # chain steps single periods; otherwise blocks of cached matrix powers
        t0 = self.time_s
        phasors = np.empty((n_periods, N_CHANNELS, 3), complex)
        bus = np.empty((n_periods, N_CHANNELS))
        period_list = np.empty(n_periods)
        done = 0
        retried = False
        while done < n_periods:
            regs = self.pwm.begin_period()
            for c in range(N_CHANNELS):
                if self._map_keys[c] != self._setting_key(c, regs):
                    self._decide(c, regs)
            period_s = regs.period_counts * self.tick_s
            pending = self.pwm.shadow is not regs
            k_len = 1 if pending else min(self.block_periods, n_periods - done)
            if k_len > 1:
                self._build_powers()
            # states at the starts of periods done .. done + k_len, all channels
            starts = np.einsum("ckij,cj->cki", self._powers[:, : k_len + 1], self.x)
            accepted = k_len
            if self._signs.shape[1]:
                currents = np.einsum("cki,cdi->ckd", starts[:, :k_len], self._sign_rows)
                wrong = ((currents >= 0.0) != self._signs[:, None, :]) & \
                    (np.abs(currents) > SIGN_TOLERANCE_A)
                bad = np.flatnonzero(wrong.any(axis=(0, 2)))
                if bad.size:
                    accepted = int(bad[0])
            if accepted == 0:
                if retried:
                    accepted = 1  # decided from this very state: take it as it is
                else:
                    # a diode changed state in this period: decide the pattern afresh
                    for c in range(N_CHANNELS):
                        self._decide(c, regs)
                    retried = True
                    continue
            retried = False
            block = starts[:, :accepted]
            phasors[done:done + accepted] = np.einsum("cki,cqi->kcq", block, self._phasor_rows)
            dq = starts[:, 1:accepted + 1, QBUS] - block[:, :, QBUS]
            bus[done:done + accepted] = dq.T / period_s
            period_list[done:done + accepted] = period_s
            self.x = starts[:, accepted].copy()
            self.pwm.end_periods(accepted)
            done += accepted
        t_start = t0 + np.concatenate(([0.0], np.cumsum(period_list)[:-1]))
        return PeriodRecord(t_start, period_list, phasors[:, :, 0], phasors[:, :, 1],
                            phasors[:, :, 2], bus)

    def _walk(self, visit) -> PwmRegisters:
        """Run one period segment by segment, calling ``visit(c, seg, topo, x_start)``."""
        regs = self.pwm.begin_period()
        for c, circuit in enumerate(self.circuits):
            x = self.x[c].copy()
            for seg in diode_pieces(regs.channels[c], regs):
                topo, _ = circuit.resolve(seg, x, self.bus_voltage)
                visit(c, seg, topo, x)
                e, _ = circuit.segment_map(topo, seg.length, regs.period_counts)
                x = e @ x
            self.x[c] = x
        self._map_keys = [None] * N_CHANNELS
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
        columns: dict[int, list[list[np.ndarray]]] = {c: [[], [], [], [], []]
                                                       for c in range(N_CHANNELS)}
        edges: list[tuple[int, int, int, bool]] = []
        last_gates: dict[int, tuple[bool, ...]] = {}
        ron = self.params.power.bridge.on_resistance_ohm

        for _ in range(n_periods):
            period_tick = self.pwm.period_start

            def visit(c: int, seg: Segment, topo: BridgeTopology, x: np.ndarray,
                      period_tick: int = period_tick) -> None:
                start_tick = period_tick + seg.start
                gates = _gate_tuple(seg)
                before = last_gates.get(c)
                for g in range(4):
                    if before is None or before[g] != gates[g]:
                        edges.append((start_tick, c, g, gates[g]))
                last_gates[c] = gates
                first = (-start_tick) % stride_ticks
                offsets = np.arange(first, seg.length, stride_ticks)
                if offsets.size == 0:
                    return
                powers = self.circuits[c].tick_powers(topo, seg.length)
                states = powers[offsets] @ x  # (s, 9)
                cols = columns[c]
                if c == 0:
                    times.append((start_tick + offsets) * self.tick_s)
                cols[0].append(states[:, VC])
                cols[1].append(topo.source_v - ron * topo.switches_on * states[:, IL])
                cols[2].append(states[:, IL])
                cols[3].append(topo.bus_sign * states[:, IL])
                cols[4].append(np.repeat([gates], offsets.size, axis=0))

            self._walk(visit)

        def stack(j: int) -> np.ndarray:
            return np.stack([np.concatenate(columns[c][j]) for c in range(N_CHANNELS)], axis=1)

        # channels share the tick grid but not segment cuts: each column is complete per
        # channel, so concatenation yields equal lengths.
        return Waveforms(np.concatenate(times), stack(0), stack(1), stack(2), stack(3),
                         np.stack([np.concatenate(columns[c][4]) for c in range(N_CHANNELS)],
                                  axis=1), edges)

    def energy_balance(self, n_periods: int) -> EnergyBalance:
        """Simulate ``n_periods`` periods accounting every energy exactly per channel.

        Quadratic integrals over each segment use ``integral expm(M^T s) Q expm(M s) ds``
        (Van Loan); the linear ones come from the accumulator states.
        """
        net = self.circuits[0].network.network
        ron = self.params.power.bridge.on_resistance_ohm
        out = {k: np.zeros(N_CHANNELS) for k in ("piezo", "switch", "winding", "motional")}
        x_begin = self.x.copy()
        stored_begin = np.array([c.network.stored_energy(self.x[k])
                                 for k, c in enumerate(self.circuits)])

        grams: dict[tuple, np.ndarray] = {}

        def quad(c: int, topo: BridgeTopology, length: int, name: str, q: np.ndarray,
                 x: np.ndarray) -> float:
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

        def forms(c: int, topo: BridgeTopology) -> dict[str, np.ndarray]:
            n_t = net.turns_ratio
            r1 = self.circuits[c].network.bvd[1]
            e_il = np.zeros(N_AUG)
            e_il[IL] = 1.0
            piezo = np.zeros((N_AUG, N_AUG))
            piezo[VC, IL] = piezo[IL, VC] = 0.5 / n_t
            piezo[VC, IM] = piezo[IM, VC] = -0.5 / n_t
            mot = np.zeros((N_AUG, N_AUG))
            mot[I1, I1] = r1
            return {"piezo": piezo, "switch": ron * topo.switches_on * np.outer(e_il, e_il),
                    "winding": net.winding_resistance_ohm * np.outer(e_il, e_il),
                    "motional": mot}

        def visit(c: int, seg: Segment, topo: BridgeTopology, x: np.ndarray) -> None:
            for name, q in forms(c, topo).items():
                out[name][c] += quad(c, topo, seg.length, name, q, x)

        for _ in range(n_periods):
            self._walk(visit)
        stored_end = np.array([c.network.stored_energy(self.x[k])
                               for k, c in enumerate(self.circuits)])
        dq = self.x[:, QBUS] - x_begin[:, QBUS]
        dd = self.x[:, QDIODE] - x_begin[:, QDIODE]
        return EnergyBalance(self.bus_voltage * dq, out["piezo"], out["switch"], out["winding"],
                             self.params.power.bridge.diode_drop_v * dd,
                             stored_end - stored_begin, out["motional"])
