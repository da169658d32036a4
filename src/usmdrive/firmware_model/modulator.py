"""The FPGA's PWM modulator: from what the bridges must produce to the PWM registers.

Each control period :meth:`Modulator.registers` takes the sequencer's
:class:`~usmdrive.firmware_model.firmware.BridgeRequest`, the bus voltage and the
board's readings of the last period, and decides the registers:

- **feed-forward**: the network inverted for the target voltages and the motional
  current the firmware expects (its current detection's estimate), with the power
  chain's model (:class:`~usmdrive.power.envelope.EnvelopeChain`) as the firmware's
  knowledge of its board;
- **soft start and stop**: ramp steps scaled from the last full feed-forward (the
  anchor), re-anchored when the ramp has moved far from it or a group is off the ramp;
- **amplitude loop**: once the drive has settled on its registers, the widths trimmed
  against the sensed voltages (:class:`~usmdrive.firmware_model.amplitude_loop.
  AmplitudeLoop`), and the feed-forward redone when the load has moved.

The pulse width is an integer count: recomputing it every period would only toggle it
between neighbours, so registers are held unless one of the rules above moves them.
"""

from __future__ import annotations

import cmath
import dataclasses
import enum
import math
from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from usmdrive.firmware_model.amplitude_loop import AmplitudeLoop, Verdict
from usmdrive.firmware_model.readings import ChainReadings
from usmdrive.firmware_model.request import BridgeRequest
from usmdrive.params.firmware import FirmwareParams
from usmdrive.power.envelope import EnvelopeChain, FeedForward, largest_change, target_phasors
from usmdrive.power.pwm import PwmRegisters, channel_settings, dead_counts_for, period_counts_for

#: amplitude ratio to the anchor's within which a ramp step is scaled rather than
#: solved (the scaling's offsets hold near the anchor's widths)
RAMP_WINDOW = (0.8, 1.25)
#: relative change of the motional current, scaled with the ramp, that ends scaling: the
#: anchor's load no longer holds (after a frequency change the modes settle to a new
#: detuning while the ramp runs)
RAMP_MOTIONAL_TOL = 0.1
#: sensed voltage (V peak) below which a group gives no admittance to measure by
MEASURABLE_V = 1.0


class _Period(NamedTuple):
    """One control period's inputs to the register decision."""

    request: BridgeRequest
    #: period counter N and the angular frequency it gives, rad/s
    period_counts: int
    omega: float
    #: bus voltage, V
    bus_v: float
    readings: ChainReadings
    #: the current detection's motional currents, A
    estimate: np.ndarray
    #: time, s
    now_s: float


class RegisterChange(enum.Enum):
    """How the last :meth:`Modulator.registers` call left the registers."""

    #: no feed-forward, ramp step or trim: the registers of the period before (or the
    #: PWM still stopped)
    HELD = "held"
    #: a trim of the amplitude loop (moves the voltage by about a count)
    TRIMMED = "trimmed"
    #: a full feed-forward or a ramp step
    NEW = "new"


class Modulator:
    """Register decisions of the FPGA, from requests and readings.

    Parameters
    ----------
    chain : EnvelopeChain
        The firmware's model of its board (network, bridges, dead time): what the
        feed-forward inverts.
    params : FirmwareParams
        The feed-forward's, the loop's and the ramp tracking's settings.
    """

    def __init__(self, chain: EnvelopeChain, params: FirmwareParams) -> None:
        self.chain = chain
        self.params = params
        self.loop = AmplitudeLoop(params)
        pwm = chain.power.pwm
        self._clk_hz = pwm.clock_hz
        self._dead = dead_counts_for(pwm.dead_time_s, pwm.clock_hz)
        #: clamped capacitance of each group by the datasheet, F
        self._c0 = tuple(net.bvd[0] for net in chain.networks)
        self._track_rad = math.radians(params.ramp_track_deg)
        self.reset()

    def reset(self) -> None:
        """Power-on state: no feed-forward, nothing learned."""
        self.loop.reset()
        #: request key (mode, direction, phase, period counts, bus) of the last feed-forward
        self._ff_key: tuple | None = None
        self._ff_amplitude = 0.0
        self._ff_motional = np.zeros(4, complex)
        #: target phasors of the last full feed-forward, V, and the widths (counts) it chose
        self._ff_targets = np.zeros(4, complex)
        self._ff_widths: tuple[int, ...] = (0, 0, 0, 0)
        self._registers: PwmRegisters | None = None
        self._last_amplitude = 0.0
        #: the feed-forward a ramp scales from and the amplitude (Vpp) it was made for;
        #: its bus voltage (V), the motional admittance it expected (S), and the
        #: dead-time offsets (counts) the last ramp step found
        self._anchor: tuple[FeedForward, float] | None = None
        self._anchor_bus = 0.0
        self._anchor_admittance = np.zeros(4, complex)
        self._ramp_offsets: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        #: the last registers a ramp step scaled from the anchor, and the amplitude loop trimmed to
        self._scaled: PwmRegisters | None = None
        self._trimmed: PwmRegisters | None = None
        #: time at which the registers last changed, s
        self._registers_since = 0.0
        #: the motional-current estimate once the drive had settled on the present
        #: registers, A (None until it has)
        self._settled_motional: np.ndarray | None = None
        #: the feed-forward was redone on the settled drive and kept the registers
        self._redo_spent = False
        #: the last full feed-forward was for a new request (not a change of the load)
        self._new_request = False
        #: per group: its current detection reads it open; the motional-current estimate
        #: (A) and the sensed voltages (V) last seen with every group connected
        self._open_groups = np.zeros(4, bool)
        self._connected: tuple[np.ndarray, tuple[complex, ...]] = (
            np.zeros(4, complex),
            (0j, 0j, 0j, 0j),
        )
        #: angular frequency the readings were taken at (the last registers'), rad/s
        self._omega_seen: float | None = None
        #: what the last period did to the registers (the tick length depends on it)
        self.change = RegisterChange.NEW

    def start_afresh(self) -> None:
        """The board changed (a fault): the next request gets a full feed-forward."""
        self._ff_key = None
        self._anchor = None
        self._scaled = None

    def settle_due_s(self) -> float | None:
        """Time (s) by which the loop's first look at a settled drive is due, if pending.

        After a new request the feed-forward could only estimate the load the motor
        settles to; after a trim or a change of load the drive is close already (None).
        """
        if self._settled_motional is None and self._new_request:
            return self._registers_since + self.params.loop_settle_s
        return None

    # ------------------------------------------------------------ the period
    def registers(
        self,
        request: BridgeRequest,
        bus_v: float,
        readings: ChainReadings,
        reading_open: Sequence[bool],
        now_s: float,
    ) -> PwmRegisters:
        """The registers for this control period.

        Parameters
        ----------
        request : BridgeRequest
            What the bridges must produce.
        bus_v : float
            Bus voltage behind the hard switch, V (0 with it open).
        readings : ChainReadings
            The board's readings at the end of the last period.
        reading_open : sequence of 4 bool
            Groups whose current detection reads them open.
        now_s : float
            Time now, s.
        """
        before = self._registers
        n = period_counts_for(request.frequency_hz, self._clk_hz)
        omega = self.chain.omega(n)
        estimate = self._motional_estimate(readings, omega, reading_open)
        registers = self._decide(_Period(request, n, omega, bus_v, readings, estimate, now_s))
        self._omega_seen = omega
        if registers is not before:
            self._registers_since = now_s
            self._settled_motional = None
            self._redo_spent = False
        if self._registers is before:
            self.change = RegisterChange.HELD
        elif self._registers is self._trimmed:
            self.change = RegisterChange.TRIMMED
        else:
            self.change = RegisterChange.NEW
        return registers

    def _motional_estimate(
        self, readings: ChainReadings, omega: float, reading_open: Sequence[bool]
    ) -> np.ndarray:
        """The motional currents the current detection implies, A: each group current
        less its clamped capacitance's share.

        A group that reads open tells nothing of the load it will have when its lead is
        back: it keeps the motional admittance last seen connected (admittance, not
        current: the sensed voltage of an open lead differs), or the feed-forward would
        widen its pulses to push the unloaded network to the target.
        """
        estimate = np.array(
            [
                i - 1j * omega * c0 * v
                for i, v, c0 in zip(
                    readings.group_currents, readings.piezo_voltages, self._c0, strict=True
                )
            ]
        )
        self._open_groups = np.array(reading_open)
        if any(reading_open):
            est, v = self._connected
            volts = np.array(readings.piezo_voltages, complex)
            admittance = np.divide(est, v, out=np.zeros(4, complex), where=np.abs(v) > MEASURABLE_V)
            estimate = np.where(
                self._open_groups & (np.abs(volts) > MEASURABLE_V), admittance * volts, estimate
            )
        else:  # kept as read; divided only when a group reads open
            self._connected = (estimate, readings.piezo_voltages)
        return estimate

    def _decide(self, period: _Period) -> PwmRegisters:
        request, n, bus_v = period.request, period.period_counts, period.bus_v
        estimate, readings = period.estimate, period.readings
        if request.amplitude_vpp <= 0.0 or bus_v <= 0.0:
            # Output off: the PWM stops with both low sides on (zero-width pulses that
            # kept switching would still drive the groups through the dead-time diodes).
            # Nothing is left to settle: the loop's first look waits for the next request.
            self._ff_key = None
            self._new_request = False
            idle = channel_settings(
                request.mode, request.direction, 0, request.phase_deg, n, dead_counts=self._dead
            )
            return dataclasses.replace(
                idle, channels=tuple(dataclasses.replace(c, enabled=False) for c in idle.channels)
            )
        key = (request.mode, request.direction, request.phase_deg, n, bus_v)
        # The feed-forward is redone when the request changes, when the amplitude has
        # moved by feed_forward_amplitude_tol (a ramp advances in such steps), and when
        # the load has moved (see _steady); in between the loop trims the widths.
        p = self.params
        ramping = request.amplitude_vpp != self._last_amplitude
        self._last_amplitude = request.amplitude_vpp
        steady = False  # the feed-forward below is redone on the settled drive
        if key == self._ff_key and self._registers is not None:
            scaled = self._registers is self._scaled
            close = (
                abs(request.amplitude_vpp - self._ff_amplitude)
                <= p.feed_forward_amplitude_tol * request.amplitude_vpp
            )
            if close and not (ramping or scaled):
                held = self._steady(request, estimate, readings, period.now_s)
                if held is not None:
                    return held
                steady = True
            elif (
                close
                and not (scaled and not ramping)
                and largest_change(estimate, self._ff_motional) <= p.feed_forward_load_tol
            ):
                return self._registers
            elif ramping and self._scalable(request, estimate, readings):
                return self._ramp_registers(request)
        return self._feed_forward(period, key, steady)

    def _feed_forward(self, period: _Period, key: tuple, steady: bool) -> PwmRegisters:
        """A full feed-forward for the request and the load as measured (a new anchor)."""
        request, n, bus_v, omega = period.request, period.period_counts, period.bus_v, period.omega
        estimate = period.estimate
        targets = target_phasors(
            request.mode, request.direction, 0.5 * request.amplitude_vpp, request.phase_deg
        )
        # The motional current to expect at the target is the motor's admittance as
        # measured (current over voltage last period) times the target voltage; while
        # ramping, last period's current belongs to a smaller voltage.
        volts = np.array(period.readings.piezo_voltages, complex)
        known = np.abs(volts) > MEASURABLE_V
        admittance = estimate / np.where(known, volts, 1.0)
        seen = self._omega_seen
        if seen is not None and omega != seen:
            # A frequency step: the admittance was measured at the old frequency. The
            # step moves the motional branch's reactance (by the datasheet L1 and C1,
            # whose difference hardly depends on where the resonance has drifted); its
            # loss, the contact's included, stays.
            for k, net in enumerate(self.chain.networks):
                if known[k] and admittance[k] != 0:
                    shift = net.motional_impedance(omega) - net.motional_impedance(seen)
                    admittance[k] = 1.0 / (1.0 / admittance[k] + shift)
        # A group with no voltage to measure by (power-on, a tiny amplitude) is expected
        # to draw what its datasheet motional branch would: the first pulses of a soft
        # start need a load, and the datasheet's is the one the firmware knows.
        prior = np.array(
            [
                t / net.motional_impedance(omega)
                for t, net in zip(targets.tolist(), self.chain.networks, strict=True)
            ]
        )
        expected = np.where(known, admittance * targets, prior)
        ff = self.chain.feed_forward(
            request.mode, request.direction, targets, expected, request.phase_deg, n, bus_v
        )
        if steady:
            # redone for the load as it now is: the baseline a further move is judged by
            self._settled_motional = estimate.copy()
            if ff.registers == self._registers:
                # It chose what runs already (a group it cannot bring to its target, an
                # open one): keep the registers, and do not redo it on this state again.
                ff = dataclasses.replace(ff, registers=self._registers)
                self._redo_spent = True
        self._new_request = key != self._ff_key
        self._ff_key = key
        self._ff_amplitude = request.amplitude_vpp
        self._ff_motional = estimate.copy()
        self._ff_targets = targets
        self._ff_widths = ff.width_counts
        self.loop.forget_probes()
        self._registers = ff.registers
        self._anchor = (ff, request.amplitude_vpp)
        self._anchor_bus = bus_v
        self._anchor_admittance = np.divide(
            expected, targets, out=np.zeros(4, complex), where=targets != 0
        )
        self._ramp_offsets = ff.offset_counts
        self._scaled = None
        return ff.registers

    def _steady(
        self, request: BridgeRequest, estimate: np.ndarray, readings: ChainReadings, now_s: float
    ) -> PwmRegisters | None:
        """Registers for a steady request, or None where a full feed-forward is due.

        After any change of the registers the drive is left to settle for
        ``loop_settle_s`` (several envelope time constants of the modes). The motional
        current it then settles to is the baseline: a move of ``feed_forward_load_tol``
        from it is a change of the load, and the feed-forward is redone. In between, the
        amplitude loop holds the voltage. A feed-forward redone on a current still
        settling from the last change would chase its own transient (near resonance the
        width moves the voltage several times what the bridge's law says).
        """
        held = self._registers
        assert held is not None and self._anchor is not None
        if now_s - self._registers_since < self.params.loop_settle_s - 1e-9:
            return held
        if self._settled_motional is None:
            self._settled_motional = estimate.copy()
        if largest_change(estimate, self._settled_motional) > self.params.feed_forward_load_tol:
            return None
        verdict = self.loop.correct(
            held,
            readings.piezo_voltages,
            self._ff_targets.tolist(),
            self._ff_widths,
            self._open_groups,
            self._redo_spent,
        )
        if verdict is Verdict.REDO:
            return None
        if verdict is Verdict.HOLD:
            return held
        # The pulse centres stay the feed-forward's: each trim rounds its edges from the
        # same centres (taken back from the rounded counts, an odd change of width would
        # move the centre by half a count, trim after trim).
        ff, amplitude = self._anchor
        registers = channel_settings(
            request.mode,
            request.direction,
            verdict,
            request.phase_deg,
            held.period_counts,
            dead_counts=self._dead,
            trim_counts=ff.trim_counts,
        )
        self._registers = registers
        self._trimmed = registers
        # a soft stop from here scales these widths, not the feed-forward's
        self._anchor = (
            dataclasses.replace(ff, registers=registers, width_counts=tuple(verdict)),
            amplitude,
        )
        return registers

    def _scalable(
        self, request: BridgeRequest, estimate: np.ndarray, readings: ChainReadings
    ) -> bool:
        """A ramp step may be scaled from the anchor: near its amplitude, the load as the
        anchor saw it (scaled with the ramp), every group on the ramp."""
        if self._anchor is None:
            return False
        amplitude, anchored = request.amplitude_vpp, self._anchor[1]
        return (
            RAMP_WINDOW[0] <= amplitude / anchored <= RAMP_WINDOW[1]
            and largest_change(estimate, self._ff_motional * amplitude / anchored)
            <= RAMP_MOTIONAL_TOL
            and self._on_ramp(readings)
        )

    def _on_ramp(self, readings: ChainReadings) -> bool:
        """Every driven group's sensed voltage is where the last registers aimed it.

        Scaling carries an anchor's miss to the ramp's end, and keeps the anchor's
        trims while the rotor's speed turns the groups' phases: a group off by
        ``ramp_track_tol`` (at least ``ramp_track_floor_v``) or ``ramp_track_deg``
        re-anchors the ramp.
        """
        amplitude = 0.5 * self._ff_amplitude
        tol = max(self.params.ramp_track_tol * amplitude, self.params.ramp_track_floor_v)
        volts = readings.piezo_voltages
        for k, target in enumerate(self._ff_targets.tolist()):
            if target == 0 or self._open_groups[k]:
                continue
            v = complex(volts[k])
            if abs(abs(v) - amplitude) > tol or abs(cmath.phase(v / target)) > self._track_rad:
                return False
        return True

    def _ramp_registers(self, request: BridgeRequest) -> PwmRegisters:
        """Registers for a ramp step, scaled from the anchor.

        :meth:`EnvelopeChain.scale_feed_forward` scales the bridge fundamental in
        proportion and finds what the dead-time diodes add at the new width (scaling
        the bare widths by the ideal bridge's law overshoots narrow pulses, whose
        fundamental is much the diodes').
        """
        assert self._anchor is not None
        ff, amplitude = self._anchor
        scaled = self.chain.scale_feed_forward(
            ff,
            request.amplitude_vpp / amplitude,
            request.mode,
            request.direction,
            request.phase_deg,
            self._anchor_bus,
            self._anchor_admittance,
            self._ramp_offsets,
        )
        self._ramp_offsets = scaled.offset_counts
        self._registers = scaled.registers
        self._ff_amplitude = request.amplitude_vpp
        self._scaled = scaled.registers
        return scaled.registers
