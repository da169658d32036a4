"""Envelope (phasor) fidelity of the power chain, and the firmware's feed-forward inverse.

Per channel: the bridge output's fundamental from the pulse pattern (dead-time diodes
decided by the bridge current, see below), the network's Thevenin equivalent at the
piezo ``V_piezo = H(w) V_bridge - Z_out(w) I_motional``, and the bus current from the
fundamental current and the bus-connection pattern ``I_bus = Re(I_bridge conj(S_1)) / 2``.

:meth:`EnvelopeChain.solve` is quasi-static (the network in its periodic steady state);
its dead-time diodes follow the exact periodic current at each dead tick, a tick whose
current sits at zero taking the share of periods the switch-exact chain spends on each
diode (:mod:`usmdrive.power.steady_diodes`), the cheaper harmonic rule kept where it
cannot be wrong.
:meth:`EnvelopeChain.step` carries the network's amplitudes ``Z = (I_L, I_m, V_c)``
through ``dZ/dt = (A - j w) Z + B (V_bridge, I_motional)``, stepped exactly with held
inputs, for transients faster than the network's settling (a few ms): soft starts,
steps. The network is linear, so the rotating frame drops nothing but what the bridge
waveform has beyond its fundamental; that part's periodic response is carried beside
``Z`` (:mod:`usmdrive.power.residual`), and the real state ``Re(Z e^{jθ})`` plus it
decides the dead-time diodes of each step (:mod:`usmdrive.power.diode_walk`).
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from usmdrive import jit
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.params.power import PowerParams
from usmdrive.power import envelope_kernels
from usmdrive.power.bridge import BridgeLayout, BridgeSpectrum, _spin_table
from usmdrive.power.diode_walk import DiodeWalk
from usmdrive.power.modal import ModalNetwork
from usmdrive.power.network import IL, IM, VC, Bvd, MatchingNetwork
from usmdrive.power.pwm import (
    N_CHANNELS,
    ChannelRegisters,
    PwmRegisters,
    channel_centres,
    channel_settings,
    dead_counts_for,
    produced_frequency,
)
from usmdrive.power.residual import WaveformResidual
from usmdrive.power.steady_diodes import SteadyDiodes, shares_of

#: fixed-point passes resolving the dead-time diodes against the bridge current
DIODE_PASSES = 6
#: relative change of the bridge current below which the diode passes stop early
DIODE_SETTLED = 1e-9
#: harmonic orders of the bridge output whose currents shape the dead-time diode decisions
ORDERS = tuple(range(1, 16))
#: the feed-forward's passes with the harmonic rule's diodes (cheap) for a wide pulse, and
#: the passes with the diodes decided exactly after them
CHEAP_PASSES = 3
EXACT_PASSES = 3
#: spectrum evaluations the feed-forward may spend per channel
FEED_FORWARD_PASSES = 10
#: pulse width, as a fraction of the period, below which the fundamental no longer
#: follows the width in proportion (the dead-time diodes make much of it): the
#: feed-forward searches such widths, and the amplitude loop leaves them alone
NARROW_FRACTION = 1.0 / len(ORDERS)
#: sum of 1/k^2 over the harmonic orders the diode rule leaves out (k > max(ORDERS))
TAIL_SUM = math.pi**2 / 6.0 - sum(1.0 / k**2 for k in ORDERS)
#: margin on the bound of the current those orders carry (the load's reactance there)
TAIL_MARGIN = 1.25
#: bridge layouts kept (four bridges times the register sets of a ramp or a retune)
LAYOUT_CACHE = 64


def law_width(fundamental_v: float, full_v: float, period_counts: int) -> float:
    """The width the ideal bridge needs for a fundamental, counts (not rounded).

    ``N/π asin(V / V_full)``, with ``V_full`` the full-width fundamental (``4/π V_bus``)
    and full width for anything beyond it. A real bridge's width is this less what its
    dead-time diodes add (:attr:`FeedForward.offset_counts`).
    """
    return period_counts / math.pi * math.asin(min(1.0, fundamental_v / full_v))


def largest_change(new: np.ndarray, old: np.ndarray) -> float:
    """Largest change between two sets of phasors, relative to the larger of the two."""
    # four elements, several times a tick: plain floats are five times faster here
    a, b = new.tolist(), old.tolist()
    scale = max(max(map(abs, a)), max(map(abs, b)), 1e-12)
    return max(abs(x - y) for x, y in zip(a, b, strict=True)) / scale


def channel_loads(params: Params) -> tuple[Bvd, Bvd, Bvd, Bvd]:
    """BVD loads of channels A, B (stator groups) and A', B' (rotor groups)."""
    stator = params.plant.stator.bvd()
    rotor = params.plant.rotor.bvd()
    return (stator, stator, rotor, rotor)


def target_phasors(
    mode: Mode, direction: Direction, amplitude_v: float, phase_deg: float
) -> np.ndarray:
    """Piezo voltage phasors the drive convention asks for (0 on channels not driven).

    A = V sin(theta), B = +-V cos(theta), A' = V sin(theta + phi), B' = +-V cos(theta + phi);
    REV flips B and B', DIFF flips B' once more.

    Parameters
    ----------
    amplitude_v : float
        Peak amplitude V (half the peak-to-peak value), V.
    """
    rot = cmath.exp(1j * math.radians(phase_deg))
    b = direction.sign
    bp = b * (-1 if mode is Mode.DIFF else 1)
    out = np.array([-1j, b, -1j * rot, bp * rot], dtype=complex) * amplitude_v
    if not mode.drives_stator:
        out[:2] = 0
    if not mode.drives_rotor:
        out[2:] = 0
    return out


@dataclass(frozen=True)
class EnvelopeState:
    """Quasi-static solution of the four channels at one instant.

    Attributes
    ----------
    v_piezo : ndarray of complex, shape (4,)
        Piezo voltage phasors, V.
    i_bridge : ndarray of complex, shape (4,)
        Bridge (primary) current phasors, A.
    v_bridge : ndarray of complex, shape (4,)
        Bridge output fundamental phasors, V.
    bus_current : ndarray of float, shape (4,)
        Mean current each bridge draws from the bus, A.
    """

    v_piezo: np.ndarray
    i_bridge: np.ndarray
    v_bridge: np.ndarray
    bus_current: np.ndarray

    @property
    def vibrator_bus_current(self) -> tuple[float, float]:
        """Supply current of the stator's and the rotor's two bridges, A."""
        return float(self.bus_current[:2].sum()), float(self.bus_current[2:].sum())


@dataclass(frozen=True)
class FeedForward:
    """Registers the feed-forward chose and whether each channel reached its target.

    Attributes
    ----------
    registers : PwmRegisters
        Registers to write.
    width_counts : tuple of int
        Pulse width per channel, counts.
    trim_counts : tuple of float
        Pulse-centre delay per channel against the nominal pattern, counts.
    clamped : tuple of bool
        True where full width could not reach the target amplitude.
    offset_counts : tuple of float
        The width the ideal bridge (fundamental ``4/π V_bus sin(π w / N)``) would need for
        the fundamental these registers give, less the width they have, counts: what
        dead time and on-resistance add (negative: take away). It stays close to
        constant as the width is scaled, so a ramp scales ``w + offset``.
    aim_rad : tuple of float
        Phase of the bridge fundamental each channel was chosen for, rad. The dead-time
        diodes move the fundamental's phase with the width as they move its amplitude,
        so a ramp re-trims its scaled widths to keep it.
    """

    registers: PwmRegisters
    width_counts: tuple[int, ...]
    trim_counts: tuple[float, ...]
    clamped: tuple[bool, ...]
    offset_counts: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
    aim_rad: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)


class EnvelopeChain:
    """Phasor model of PWM, bridges and networks for the four channels.

    Parameters
    ----------
    power : PowerParams
        Power-chain parameters.
    loads : sequence of 4 BVD tuples
        (C0, R1, L1, C1) of each channel's piezo group.
    """

    def __init__(self, power: PowerParams, loads: Sequence[Bvd]) -> None:
        self.power = power
        self.networks = tuple(MatchingNetwork(power.network, tuple(bvd)) for bvd in loads)
        self.loop_resistance = (
            power.network.winding_resistance_ohm + 2.0 * power.bridge.on_resistance_ohm
        )
        #: network amplitudes (I_L, I_m, V_c) of each channel for :meth:`step`, A and V
        self.amplitudes = np.zeros((N_CHANNELS, 3), complex)
        #: drive phase theta (rad, mod 2 pi) at the start of the next :meth:`step`
        self.phase = 0.0
        self._step_cache: dict[tuple[int, float, float], tuple[np.ndarray, ...]] = {}
        self._admittance_cache: dict[tuple[int, float], np.ndarray] = {}
        self._thevenin_cache: dict[tuple[int, float], tuple[complex, complex]] = {}
        #: bridge layouts of the register sets in use (a solve asks several currents of one)
        self._layouts: dict[tuple[ChannelRegisters, int, int, float], BridgeLayout] = {}
        #: e^{j k θ} at the dead ticks of a layout, for the harmonic current there
        self._dead_turns: dict[int, tuple[BridgeLayout, np.ndarray]] = {}
        tick_s = 1.0 / power.pwm.clock_hz
        modal = [ModalNetwork.build(net, self.loop_resistance, tick_s) for net in self.networks]
        self._residuals = tuple(WaveformResidual(m) for m in modal)
        self._walks = tuple(DiodeWalk(m) for m in modal)
        self._steady = tuple(SteadyDiodes(m) for m in modal)
        #: waveform each channel's amplitudes were last stepped with (None: bridge at rest)
        self._waves: list[tuple[BridgeLayout, np.ndarray, float] | None] = [None] * N_CHANNELS

    @classmethod
    def from_params(cls, params: Params) -> EnvelopeChain:
        """Chain for the parameter set's stator and rotor loads."""
        return cls(params.power, channel_loads(params))

    def omega(self, period_counts: int) -> float:
        """Angular frequency produced by period counter N, rad/s."""
        return 2.0 * math.pi * produced_frequency(period_counts, self.power.pwm.clock_hz)

    def solve(
        self, registers: PwmRegisters, bus_voltage: float, motional: Sequence[complex]
    ) -> EnvelopeState:
        """Piezo voltages, bridge currents and bus currents for given motional currents.

        Parameters
        ----------
        registers : PwmRegisters
            Active PWM registers.
        bus_voltage : float
            Bridge supply voltage (0 with the hard switch open), V.
        motional : sequence of 4 complex
            Motional current phasors of A, B, A', B' from the plant, A.
        """
        return self._solve(registers, bus_voltage, motional)[0]

    def _solve(
        self,
        registers: PwmRegisters,
        bus_voltage: float,
        motional: Sequence[complex],
        per_volt: Sequence[complex] | None = None,
    ) -> tuple[EnvelopeState, list[BridgeSpectrum]]:
        """:meth:`solve`, and the bridge spectra it settled on.

        ``per_volt`` (A/V per channel) adds a motional current in proportion to the
        bridge's fundamental: a linear motional branch (see :meth:`solve_load`).
        """
        w = self.omega(registers.period_counts)
        v_p = np.zeros(N_CHANNELS, complex)
        i_b = np.zeros(N_CHANNELS, complex)
        v_b = np.zeros(N_CHANNELS, complex)
        i_bus = np.zeros(N_CHANNELS)
        specs = []
        for k, net in enumerate(self.networks):
            h, z_out = self._thevenin(k, w)
            i_mot = complex(motional[k])
            gain = 0j if per_volt is None else complex(per_volt[k])
            spec = self._channel_spectrum(k, registers, bus_voltage, w, i_mot, gain)
            i_mot += gain * spec.fundamental
            v_p[k] = h * spec.fundamental - z_out * i_mot
            i_b[k] = net.bridge_current(w, self.loop_resistance, spec.fundamental, v_p[k])
            v_b[k] = spec.fundamental
            i_bus[k] = 0.5 * (i_b[k] * spec.bus_switching.conjugate()).real
            specs.append(spec)
        return EnvelopeState(v_p, i_b, v_b, i_bus), specs

    def _channel_spectrum(
        self,
        k: int,
        registers: PwmRegisters,
        bus_voltage: float,
        w: float,
        i_mot: complex,
        gain: complex,
    ) -> BridgeSpectrum:
        """Bridge k's spectrum, its dead-time diodes decided on the steady current.

        The motional current is ``i_mot + gain V_bridge`` (A; ``gain`` in A/V: a load
        whose current follows the voltage these registers give).
        """
        h, z_out = self._thevenin(k, w)
        layout = self._layout(k, registers, bus_voltage)
        steady = self._steady[k]
        if steady.has_shares(layout):
            # these registers were solved before (the engine solves again as the
            # motor's current moves): their diodes start the periodic decision
            return layout.spectrum_of(*steady.decide(layout, i_mot, w, per_volt=gain))
        # The harmonic rule is cheap and, away from the zero crossings, exact; where the
        # current comes near 0 at a dead tick the periodic current decides instead,
        # starting from the harmonic rule's diodes.
        spec, current = self._harmonic_diodes(k, registers, bus_voltage, w, h, z_out, i_mot, gain)
        assert spec.levels is not None
        guess = shares_of(layout, spec.levels)
        primary = (
            abs(h * spec.fundamental - z_out * (i_mot + gain * spec.fundamental))
            / self.networks[k].network.turns_ratio
        )
        if self._clear_of_zero(k, spec, current, w, TAIL_MARGIN * primary):
            steady.remember(layout, guess)
            return spec
        return layout.spectrum_of(*steady.decide(layout, i_mot, w, guess, gain))

    def _harmonic_diodes(
        self,
        k: int,
        registers: PwmRegisters,
        bus_voltage: float,
        w: float,
        h: complex,
        z_out: complex,
        i_mot: complex,
        per_volt: complex,
    ) -> tuple[BridgeSpectrum, np.ndarray]:
        """Bridge k's spectrum with its dead-time diodes by the harmonic rule.

        The piezo voltage is ``h V_bridge - z_out (i_mot + per_volt V_bridge)`` (the
        channel's Thevenin equivalent loaded by the motional current, V); the diodes
        follow the bridge current (fundamental plus harmonics up to the 15th), which
        follows the piezo voltage, so a few fixed-point passes settle them.

        Returns
        -------
        (spectrum, current)
            The spectrum, and that current at each dead tick's start, A.
        """
        if jit.enabled():
            layout = self._layout(k, registers, bus_voltage)
            decided, current_at = envelope_kernels.harmonic_diodes(
                layout.weight,
                layout.source_pos,
                layout.source_neg,
                layout.dead_pieces,
                self._turns(layout),
                self._ripple_admittance(k, w),
                h,
                z_out,
                i_mot,
                per_volt,
                self.networks[k].series_impedance(w, self.loop_resistance),
                self.networks[k].network.turns_ratio,
                DIODE_PASSES,
                DIODE_SETTLED,
            )
            return layout.spectrum_by_sign(decided), current_at
        net = self.networks[k]
        current = 0j
        ripple = np.zeros(len(ORDERS) - 1, complex)
        for _ in range(DIODE_PASSES):
            spec = self._spectrum(k, registers, bus_voltage, current, ripple)
            v_piezo = h * spec.fundamental - z_out * (i_mot + per_volt * spec.fundamental)
            previous = current
            current = net.bridge_current(w, self.loop_resistance, spec.fundamental, v_piezo)
            ripple = self._ripple(k, w, spec)
            if abs(current - previous) <= DIODE_SETTLED * abs(current):
                break  # the diodes' pattern has stopped moving
        assert spec.layout is not None
        return spec, self._dead_current(spec.layout, current, ripple)

    def _dead_current(
        self, layout: BridgeLayout, current: complex, ripple: np.ndarray
    ) -> np.ndarray:
        """The harmonic current (fundamental ``current``, orders 2 and up ``ripple``, A)
        at each dead tick's start, A."""
        return np.einsum(
            "tk,k->t", self._turns(layout), np.concatenate(([current], ripple))
        ).real

    def _turns(self, layout: BridgeLayout) -> np.ndarray:
        """``e^{j k θ}`` at each dead tick's start of a layout (rows) per order (cached)."""
        hit = self._dead_turns.get(id(layout))
        if hit is None or hit[0] is not layout:
            if len(self._dead_turns) >= LAYOUT_CACHE:
                self._dead_turns.clear()
            # the period's Fourier table holds them: e^{j k θ} = conj(e^{-j k 2π s / N})
            period = round(float(layout.length.sum()))
            tau = layout.start[layout.dead_pieces].astype(int)
            hit = (layout, _spin_table(period, ORDERS)[tau].conj())
            self._dead_turns[id(layout)] = hit
        return hit[1]

    def _clear_of_zero(
        self, k: int, spec: BridgeSpectrum, current: np.ndarray, omega: float, primary_v: float
    ) -> bool:
        """The harmonic rule's current is too far from 0 at every dead tick to be wrong.

        The periodic current differs from its harmonics up to order K by the rest,
        ``sum |V_k| / |Z_in(k w)|`` over ``k > K``, and by the mean: ``V_0 / R`` (the
        magnetising inductance shorts it; a pattern whose half-periods differ by a tick
        drives some 0.3 A). ``|V_k| <= TV / (pi k)`` for a piecewise-constant waveform of
        total variation TV per period, and above the network's resonance
        ``|Z_in(k w)|`` is nearly ``k w L``. Where the harmonic
        current at each dead tick clears that bound (with a margin) by more than a
        tick's change on its diode (at most ``kappa (|level| + primary_v)``, with
        ``primary_v`` a bound on the primary voltage, V), the exact current has the same
        sign and does not reach 0 within the tick: the harmonic rule's diodes are then
        the periodic decision itself.
        """
        layout = spec.layout
        assert layout is not None and spec.levels is not None
        if not len(layout.dead_pieces):
            return True
        if jit.enabled():
            return bool(envelope_kernels.clear_of_zero(
                spec.levels, layout.length, layout.dead_pieces, layout.source_pos,
                layout.source_neg, np.ascontiguousarray(current),
                TAIL_MARGIN * TAIL_SUM / (math.pi * omega * self.networks[k].inductance_h),
                self.loop_resistance, self._steady[k].kappa, primary_v,
            ))
        levels = spec.levels
        variation = float(np.abs(np.diff(levels, append=levels[:1])).sum())
        inductance = self.networks[k].inductance_h
        mean = abs(float(levels @ layout.length)) / float(layout.length.sum())
        tail = (
            TAIL_MARGIN * variation * TAIL_SUM / (math.pi * omega * inductance)
            + mean / self.loop_resistance
        )
        dead = layout.dead_pieces
        level = max(
            float(np.abs(layout.source_neg[dead]).max()),
            float(np.abs(layout.source_pos[dead]).max()),
        )
        step = self._steady[k].kappa * (level + primary_v)
        return float(np.abs(current).min()) > tail + step

    def _spectrum(
        self,
        k: int,
        registers: PwmRegisters,
        bus_voltage: float,
        current: complex,
        ripple: np.ndarray,
    ) -> BridgeSpectrum:
        """Bridge k's harmonics with diodes decided by fundamental plus harmonic currents."""
        layout = self._layout(k, registers, bus_voltage)
        return layout.spectrum_by_sign(self._dead_current(layout, current, ripple))

    def _layout(self, k: int, registers: PwmRegisters, bus_voltage: float) -> BridgeLayout:
        """Bridge k's layout for its registers and the bus voltage (cached)."""
        # keyed by what the layout depends on: a retune often moves some channels only
        key = (registers.channels[k], registers.period_counts, registers.dead_counts, bus_voltage)
        layout = self._layouts.get(key)
        if layout is None:
            if len(self._layouts) >= LAYOUT_CACHE:
                self._layouts.clear()
            layout = BridgeLayout.build(
                registers.channels[k], registers, self.power.bridge, bus_voltage, ORDERS
            )
            self._layouts[key] = layout
        return layout

    def _thevenin(self, k: int, omega: float) -> tuple[complex, complex]:
        """Bridge k's network's Thevenin equivalent ``(H, Z_out)`` at ``omega`` (cached):
        a solve asks it three times a channel."""
        key = (k, omega)
        hit = self._thevenin_cache.get(key)
        if hit is None:
            hit = self.networks[k].thevenin(omega, self.loop_resistance)
            if len(self._thevenin_cache) > 256:
                self._thevenin_cache.clear()
            self._thevenin_cache[key] = hit
        return hit

    def output_impedances(self, omega: float) -> np.ndarray:
        """``Z_out`` of every channel's network at ``omega`` (see
        :meth:`MatchingNetwork.thevenin`), ohm; from the cached Thevenin equivalents."""
        return np.array([self._thevenin(k, omega)[1] for k in range(N_CHANNELS)])

    def _ripple(self, k: int, omega: float, spec: BridgeSpectrum) -> np.ndarray:
        """Harmonic currents ``V_k / Z_in(k w)`` of bridge k (orders 2 and up), A."""
        return spec.voltage[1:] * self._ripple_admittance(k, omega)

    def _ripple_admittance(self, k: int, omega: float) -> np.ndarray:
        """``1 / Z_in(k w)`` of bridge k's network for orders 2 and up, S (cached)."""
        key = (k, omega)
        y = self._admittance_cache.get(key)
        if y is None:
            net = self.networks[k]
            y = np.array(
                [1.0 / net.input_impedance(m * omega, self.loop_resistance) for m in ORDERS[1:]]
            )
            if len(self._admittance_cache) > 256:
                self._admittance_cache.clear()
            self._admittance_cache[key] = y
        return y

    def _step_maps(self, k: int, omega: float, dt: float) -> tuple[np.ndarray, ...]:
        """Exact held-input step of channel k's rotating-frame network (cached).

        Returns ``(Phi, J_mean, J_image)`` acting on ``y = (Z, V_bridge, I_motional)``:
        ``Phi`` is ``expm(F dt)``, ``J_mean = (1/dt) int_0^dt expm(F s) ds`` and
        ``J_image = (1/dt) int_0^dt expm((F + 2 j w) s) ds``.
        """
        key = (k, omega, dt)
        hit = self._step_cache.get(key)
        if hit is not None:
            return hit
        a, b_u, _ = self.networks[k].state_matrices(self.loop_resistance)
        c0 = self.networks[k].bvd[0]
        sel = [IL, IM, VC]
        f = np.zeros((5, 5), complex)
        f[:3, :3] = a[np.ix_(sel, sel)] - 1j * omega * np.eye(3)
        f[:3, 3] = b_u[sel]  # bridge voltage
        f[2, 4] = -1.0 / c0  # motional current drawn from the piezo node

        def integral(shift: complex) -> np.ndarray:
            big = np.zeros((10, 10), complex)
            big[:5, :5] = f + shift * np.eye(5)
            big[:5, 5:] = np.eye(5)
            return expm(big * dt)[:5, 5:] / dt

        maps = (expm(f * dt), integral(0.0), integral(2j * omega))
        if len(self._step_cache) > 256:
            self._step_cache.clear()
        self._step_cache[key] = maps
        return maps

    def step(
        self, dt: float, registers: PwmRegisters, bus_voltage: float, motional: Sequence[complex]
    ) -> EnvelopeState:
        """Advance the network amplitudes by ``dt`` with registers and motional currents held.

        Parameters
        ----------
        dt : float
            Step, s (any length: the step is exact for held inputs).
        registers, bus_voltage, motional
            As for :meth:`solve`.

        Returns
        -------
        EnvelopeState
            The fundamental phasors a demodulation over the step would report (for ``dt``
            of one period exactly what the switch-exact chain reports per period: the
            mean of the amplitudes plus the image of their fast part), and bus currents.

        Notes
        -----
        The dead-time diodes are decided once per step by walking one period from the
        real state at its start (:class:`~usmdrive.power.diode_walk.DiodeWalk`), as the
        switch-exact chain does tick by tick; a step of several periods holds them. A
        waveform unlike the last one moves ``Z`` by the difference of their residuals,
        which keeps the real state continuous (see :mod:`usmdrive.power.residual`).
        """
        w = self.omega(registers.period_counts)
        v_p = np.zeros(N_CHANNELS, complex)
        i_b = np.zeros(N_CHANNELS, complex)
        v_b = np.zeros(N_CHANNELS, complex)
        i_bus = np.zeros(N_CHANNELS)
        image_phase = cmath.exp(-2j * self.phase)
        turn = cmath.exp(1j * self.phase)
        for k in range(N_CHANNELS):
            # the real state now: amplitudes plus the residual of the waveform they ran on
            old = self._waves[k]
            residual = self._residuals[k]
            r_old = residual.at(*old, self.phase) if old is not None else np.zeros(3)
            state = (self.amplitudes[k] * turn).real + r_old
            layout = self._layout(k, registers, bus_voltage)
            levels, bus = self._walks[k].decide(layout, state, complex(motional[k]), w, self.phase)
            spec = layout.spectrum_of(levels, bus)
            if (
                old is None
                or old[0] is not layout
                or old[2] != w
                or not np.array_equal(old[1], levels)
            ):
                # a new waveform, a new residual: the real state stays where it is
                r_new = residual.at(layout, levels, w, self.phase)
                self.amplitudes[k] += (r_old - r_new) * turn.conjugate()
                self._waves[k] = (layout, levels, w)
            phi, j_mean, j_image = self._step_maps(k, w, dt)
            y = np.concatenate((self.amplitudes[k], [spec.fundamental, motional[k]]))
            mean = j_mean @ y
            demod = mean[:3] + image_phase * np.conj(j_image @ y)[:3]
            self.amplitudes[k] = (phi @ y)[:3]
            v_p[k], i_b[k], v_b[k] = demod[2], demod[0], spec.fundamental
            i_bus[k] = 0.5 * (mean[0] * spec.bus_switching.conjugate()).real
        self.phase = (self.phase + w * dt) % (2.0 * math.pi)
        return EnvelopeState(v_p, i_b, v_b, i_bus)

    def settle(
        self, registers: PwmRegisters, bus_voltage: float, motional: Sequence[complex]
    ) -> EnvelopeState:
        """Set the amplitudes of :meth:`step` to the quasi-static solution."""
        state, specs = self._solve(registers, bus_voltage, motional)
        w = self.omega(registers.period_counts)
        for k, net in enumerate(self.networks):
            i_m = state.v_piezo[k] / (
                net.network.turns_ratio * 1j * w * net.network.magnetizing_inductance_h
            )
            self.amplitudes[k] = (state.i_bridge[k], i_m, state.v_piezo[k])
            # the periodic state with this waveform: its residual is already in place
            self._waves[k] = (specs[k].layout, specs[k].levels, w)
        return state

    def solve_load(
        self, registers: PwmRegisters, bus_voltage: float, motional_impedance: Sequence[complex]
    ) -> EnvelopeState:
        """Steady state with a linear impedance as each channel's motional branch.

        Solves ``V = H V_bridge / (1 + Z_out / Z_mot)`` in closed form; only the dead-time
        diodes are iterated (the motional current ``V / Z_mot`` follows them, linearly).

        Parameters
        ----------
        motional_impedance : sequence of 4 complex
            Impedance of each channel's motional branch, ohm.
        """
        return self.solve_admittance(
            registers, bus_voltage, [1.0 / complex(z) for z in motional_impedance]
        )

    def solve_admittance(
        self, registers: PwmRegisters, bus_voltage: float, admittance: Sequence[complex]
    ) -> EnvelopeState:
        """Steady state with each group's motional current ``Y V`` (the motor's load).

        Like :meth:`solve_load` with ``Z_mot = 1 / Y``, and ``Y = 0`` allowed (no load).
        The dead-time diodes are decided on the current the load draws *at the voltage
        these registers give*: with narrow pulses the diodes make most of the
        fundamental, and the current at another voltage decides them otherwise.

        Parameters
        ----------
        admittance : sequence of 4 complex
            Motional admittance of each group, motional current over piezo voltage, S.
        """
        w = self.omega(registers.period_counts)
        per_volt = [self._per_volt(k, w, complex(y)) for k, y in enumerate(admittance)]
        return self._solve(registers, bus_voltage, np.zeros(N_CHANNELS, complex), per_volt)[0]

    def _per_volt(self, k: int, w: float, admittance: complex) -> complex:
        """Motional current per volt of bridge k's fundamental with a motional admittance
        (S) as its load: ``Y H / (1 + Z_out Y)``, A/V."""
        h, z_out = self._thevenin(k, w)
        return admittance * h / (1.0 + z_out * admittance)

    def solve_linear(self, registers: PwmRegisters, bus_voltage: float) -> EnvelopeState:
        """Steady state with each load's linear BVD branch supplying the motional current."""
        w = self.omega(registers.period_counts)
        return self.solve_load(
            registers, bus_voltage, [net.motional_impedance(w) for net in self.networks]
        )

    def feed_forward(
        self,
        mode: Mode,
        direction: Direction,
        targets: Sequence[complex],
        motional: Sequence[complex],
        phase_deg: float,
        period_counts: int,
        bus_voltage: float,
    ) -> FeedForward:
        """Pulse widths and phase trims giving the target piezo voltage phasors.

        Inverts the network (``V_bridge = (V_target + Z_out I_m) / H``) and then the
        pulse pattern, dead time included: wide pulses by a few proportional corrections,
        narrow ones (below 1/15 of the period) by a bracketed search (see
        :meth:`_invert_channel`). A target beyond full width is clamped to full width and
        flagged.

        Parameters
        ----------
        mode, direction : Mode, Direction
            Drive setting (channels not driven get zero width).
        targets : sequence of 4 complex
            Wanted piezo voltage phasors, V (see :func:`target_phasors`).
        motional : sequence of 4 complex
            Expected motional current phasors, A.
        phase_deg : float
            phi of A', B' against A, B, degrees (sets the nominal pattern).
        period_counts : int
            Period counter N.
        bus_voltage : float
            Bus voltage, V.
        """
        n = period_counts
        w = self.omega(n)
        dead = dead_counts_for(self.power.pwm.dead_time_s, self.power.pwm.clock_hz)
        full = 4.0 / math.pi * max(bus_voltage, 1e-12)
        nominal = channel_settings(mode, direction, 0, phase_deg, n, dead_counts=dead)
        centres = channel_centres(mode, direction, phase_deg, n)
        widths = [0] * N_CHANNELS
        trims = [0.0] * N_CHANNELS
        clamped = [False] * N_CHANNELS
        got_amp = [0.0] * N_CHANNELS  # |fundamental| of the registers chosen, V
        aims = [0.0] * N_CHANNELS
        for k, net in enumerate(self.networks):
            if not nominal.channels[k].enabled or targets[k] == 0:
                continue
            h, z_out = self._thevenin(k, w)
            wanted = (targets[k] + z_out * motional[k]) / h
            aims[k] = cmath.phase(wanted)
            per_volt = self._per_volt(k, w, complex(motional[k]) / complex(targets[k]))
            if abs(wanted) < full * math.sin(math.pi * NARROW_FRACTION):  # a narrow width
                # A narrow pulse: the proportional correction below overshoots there.
                # Its fundamental is mostly the dead-time diodes', which follow the
                # current the load draws at the voltage the pulse gives, not at the
                # target. The other group of the same vibrator, if already found for
                # about the same fundamental, starts the search near its answer (what
                # the diodes add is much the same for both), which saves most passes.
                sibling = k - 1 if k % 2 else None
                first = None
                if (
                    sibling is not None
                    and got_amp[sibling] > 0.0
                    and abs(abs(wanted) / got_amp[sibling] - 1.0) < 0.05
                ):
                    offset = law_width(got_amp[sibling], full, n) - widths[sibling]
                    first = round(law_width(abs(wanted), full, n) - offset)
                widths[k], trims[k], clamped[k], got_amp[k] = self._invert_channel(
                    k,
                    mode,
                    direction,
                    widths,
                    trims,
                    phase_deg,
                    n,
                    dead,
                    bus_voltage,
                    centres[k],
                    wanted,
                    per_volt,
                    first,
                )
                continue
            # Wide pulses: proportional corrections with the harmonic rule's diodes (cheap)
            # until the counts stop moving, then with the diodes decided as solve() does
            # (where the current passes near 0 at a dead tick the harmonic rule errs).
            command = wanted
            ripple = np.zeros(len(ORDERS) - 1, complex)
            last_channel = None
            exact = last_exact = False
            for pass_no in range(CHEAP_PASSES + EXACT_PASSES):
                # exact once the cheap passes settle, or once they have had their passes
                # (where the current passes near 0 at a dead tick they may toggle)
                exact = exact or pass_no >= CHEAP_PASSES
                ratio = abs(command) / full
                clamped[k] = bool(ratio > 1.0)
                widths[k] = n // 2 if clamped[k] else round(n / math.pi * math.asin(ratio))
                centre = (-cmath.phase(command) / (2.0 * math.pi) * n) % n
                trims[k] = (centre - centres[k] + n / 2.0) % n - n / 2.0
                regs = channel_settings(
                    mode, direction, widths, phase_deg, n, dead_counts=dead, trim_counts=trims
                )
                if regs.channels[k] == last_channel:
                    if last_exact:
                        break  # the counts no longer move: a further pass gives the same
                    exact = True  # settled on the cheap rule: these counts, exactly
                last_channel = regs.channels[k]
                last_exact = exact
                if exact:
                    got = self._channel_spectrum(k, regs, bus_voltage, w, 0j, per_volt).fundamental
                else:
                    v_piezo = h * command - z_out * motional[k]
                    current = net.bridge_current(w, self.loop_resistance, command, v_piezo)
                    spec = self._spectrum(k, regs, bus_voltage, current, ripple)
                    ripple = self._ripple(k, w, spec)
                    got = spec.fundamental
                got_amp[k] = abs(got)  # the last registers evaluated are the ones kept
                if got == 0:
                    break
                # the fundamental is close to proportional to sin(π w / N) for wide pulses
                command = command * wanted / got
        regs = channel_settings(
            mode, direction, widths, phase_deg, n, dead_counts=dead, trim_counts=trims
        )
        offsets = tuple(
            law_width(a, full, n) - wk if a > 0.0 else 0.0
            for a, wk in zip(got_amp, widths, strict=True)
        )
        return FeedForward(regs, tuple(widths), tuple(trims), tuple(clamped), offsets, tuple(aims))

    def scale_feed_forward(
        self,
        anchor: FeedForward,
        ratio: float,
        mode: Mode,
        direction: Direction,
        phase_deg: float,
        bus_voltage: float,
        admittance: Sequence[complex],
        offsets: Sequence[float],
    ) -> FeedForward:
        """The anchor's registers for ``ratio`` times the amplitude it was made for.

        A soft start or stop moves the amplitude every control period; a full
        feed-forward each time is costly. The network is linear, so the bridge
        fundamental needed scales with the amplitude (the motor's motional admittance
        taken as the anchor saw it). The fundamental follows the ideal bridge's
        ``sin(π (w + offset) / N)``, with ``offset`` what the dead time and on-resistance
        add. That offset moves with the width where the pulse edges pass the current's
        zero crossings, so the width from the last offset is checked once: the offset
        found there gives the width kept. The diodes move the fundamental's phase there
        too: the same check re-trims the pulse to the phase the anchor aimed at
        (``aim_rad``), from the centre its counts really gave.

        Parameters
        ----------
        anchor : FeedForward
            The last full feed-forward (its ``offset_counts`` give the fundamental it
            produced).
        ratio : float
            Amplitude wanted over the anchor's.
        mode, direction, phase_deg : Mode, Direction, float
            The drive setting the anchor was made for.
        bus_voltage : float
            Bus voltage, V.
        admittance : sequence of 4 complex
            Motional admittance of each group as the anchor expected it, S.
        offsets : sequence of 4 float
            Offsets to start from, counts (the last scaling's, or the anchor's).

        Returns
        -------
        FeedForward
            The scaled registers, widths and trims; ``offset_counts`` as found at them.
        """
        regs0 = anchor.registers
        n = regs0.period_counts
        w = self.omega(n)
        full = 4.0 / math.pi * max(bus_voltage, 1e-12)
        out_offsets = list(offsets)

        def width_for(wanted: float, offset: float) -> int:
            if wanted >= full:
                return n // 2
            return int(min(n // 2, max(round(law_width(wanted, full, n) - offset), 0)))

        wanted = [0.0] * N_CHANNELS
        widths = list(anchor.width_counts)
        trims = list(anchor.trim_counts)
        centres = channel_centres(mode, direction, phase_deg, n)
        for k, (w0, off0) in enumerate(zip(anchor.width_counts, anchor.offset_counts, strict=True)):
            if w0 > 0:
                wanted[k] = full * math.sin(math.pi * min(n / 2.0, max(w0 + off0, 0.0)) / n)
                wanted[k] *= ratio
                widths[k] = width_for(wanted[k], out_offsets[k])

        def registers(widths: list[int]) -> PwmRegisters:
            return channel_settings(
                mode,
                direction,
                widths,
                phase_deg,
                n,
                dead_counts=regs0.dead_counts,
                trim_counts=trims,
            )

        regs = registers(widths)
        checked = regs
        for k in range(N_CHANNELS):
            if widths[k] <= 0 or widths[k] >= n // 2:
                continue
            got = self._channel_spectrum(
                k, checked, bus_voltage, w, 0j, self._per_volt(k, w, complex(admittance[k]))
            ).fundamental
            if got != 0:
                out_offsets[k] = law_width(abs(got), full, n) - widths[k]
                # a later centre lags the fundamental by 2π/N a count; the rounding of the
                # edges is counted in, so the trim is what puts the centre where wanted
                rise = checked.channels[k].rise_a
                placed = (rise + widths[k] / 2.0 - centres[k] - trims[k] + n / 2.0) % n - n / 2.0
                lead = math.remainder(cmath.phase(got) - anchor.aim_rad[k], 2.0 * math.pi)
                trims[k] += placed + lead * n / (2.0 * math.pi)
                widths[k] = width_for(wanted[k], out_offsets[k])
        regs = registers(widths)
        clamped = tuple(wk >= n // 2 and wk > 0 for wk in widths)
        return FeedForward(
            regs, tuple(widths), tuple(trims), clamped, tuple(out_offsets), anchor.aim_rad
        )

    def _invert_channel(
        self,
        k: int,
        mode: Mode,
        direction: Direction,
        widths: list[int],
        trims: list[float],
        phase_deg: float,
        n: int,
        dead: int,
        bus_voltage: float,
        centre_nominal: float,
        wanted: complex,
        per_volt: complex,
        first_width: int | None = None,
    ) -> tuple[int, float, bool, float]:
        """Pulse width (counts), trim (counts), clamp flag giving bridge k's fundamental
        ``wanted`` (V), and the fundamental's amplitude at that width (V).

        The fundamental grows monotonically with the width but not in proportion: below
        a few dead times the diodes' conduction dominates and the width hardly moves it,
        where a proportional correction overshoots to full width. So the width is
        searched by secant steps in ``sin(π w / N)`` (the ideal bridge's law) kept inside
        a bracket, and the phase trim corrected by the angle still missing. It starts from
        ``first_width`` if given.
        """
        target = abs(wanted)
        full = 4.0 / math.pi * max(bus_voltage, 1e-12)
        angle = cmath.phase(wanted)
        w = self.omega(n)
        lo_w, hi_w = 0, n // 2  # |got(lo)| < target <= |got(hi)| once both are seen
        lo_amp, hi_amp = 0.0, math.inf
        bracket_trim = math.inf  # trim (counts) at which the bracket was found
        best = (math.inf, 0, 0.0, 0.0)
        if first_width is None:
            # the ideal bridge's width plus what the diodes take from a narrow pulse when
            # the current lags its voltage, about a dead time and a tick: a start close
            # to the answer saves the search passes
            first_width = round(law_width(target, full, n)) + dead + 1
        width = first_width
        last: ChannelRegisters | None = None
        for _ in range(FEED_FORWARD_PASSES):
            width = min(max(width, 0), n // 2)
            centre = (-angle / (2.0 * math.pi) * n) % n
            trim = (centre - centre_nominal + n / 2.0) % n - n / 2.0
            trial_w = list(widths)
            trial_t = list(trims)
            trial_w[k], trial_t[k] = width, trim
            regs = channel_settings(
                mode, direction, trial_w, phase_deg, n, dead_counts=dead, trim_counts=trial_t
            )
            key = regs.channels[k]  # the counts the FPGA gets
            if key == last:
                break  # the counts no longer move: a further pass gives the same registers
            last = key
            got = self._channel_spectrum(k, regs, bus_voltage, w, 0j, per_volt).fundamental
            amp = abs(got)
            error = abs(amp - target)
            if error < best[0]:
                best = (error, width, trim, amp)
            if got != 0:
                angle += cmath.phase(wanted / got)
            if abs(trim - bracket_trim) >= 0.5 and width >= NARROW_FRACTION * n:
                # The dead-time diodes follow where the edges fall on the current, so a
                # width's fundamental depends on the trim too: a bracket found at another
                # trim no longer holds. (Narrow pulses keep theirs: there the diodes
                # dominate and the phase correction wanders; the bracket keeps it finite.)
                lo_w, hi_w, lo_amp, hi_amp = 0, n // 2, 0.0, math.inf
                bracket_trim = trim
            if amp < target:
                lo_w, lo_amp = max(lo_w, width), amp
            else:
                hi_w, hi_amp = min(hi_w, width), amp
            if amp < target and width >= n // 2:
                return n // 2, trim, True, amp  # full width cannot reach it
            if hi_w - lo_w <= 1 and hi_amp < math.inf:
                break
            # secant in s = sin(pi w / N) between the bracket ends seen so far
            s_lo = math.sin(math.pi * lo_w / n)
            if hi_amp < math.inf:
                s_hi = math.sin(math.pi * hi_w / n)
                frac = (target - lo_amp) / (hi_amp - lo_amp) if hi_amp > lo_amp else 0.5
                s_new = s_lo + frac * (s_hi - s_lo)
            else:
                s_now = math.sin(math.pi * width / n)
                s_new = s_now * target / amp if amp > 0.0 else 2.0 * s_now + 1.0 / n
            nxt = round(n / math.pi * math.asin(min(1.0, s_new)))
            if hi_amp < math.inf:
                nxt = min(max(nxt, lo_w + 1), hi_w - 1) if hi_w - lo_w > 1 else hi_w
            width = nxt
        error, width, trim, amp = best
        return width, trim, False, amp

    def linear_feed_forward(
        self,
        mode: Mode,
        direction: Direction,
        amplitude_v: float,
        phase_deg: float,
        period_counts: int,
        bus_voltage: float,
    ) -> FeedForward:
        """Feed-forward with the motional current expected from the linear BVD branch."""
        targets = target_phasors(mode, direction, amplitude_v, phase_deg)
        w = self.omega(period_counts)
        motional = [targets[k] / net.motional_impedance(w) for k, net in enumerate(self.networks)]
        return self.feed_forward(
            mode, direction, targets, motional, phase_deg, period_counts, bus_voltage
        )
