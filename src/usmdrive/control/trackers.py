"""Frequency trackers that keep an ultrasonic motor at its operating point.

Both speak only the serial protocol through :class:`~usmdrive.host.DriveClient`. Each
iteration they let time pass (``SYST:STEP`` on a virtual-clock emulator, a sleep on a
real port), read the drive's measurements and move the frequency. On a virtual clock an
iteration is one line and one response message: the frequency the last sample asked
for, the step and the next sample (``FREQ f;:SYST:STEP p;:MEAS:FREQ?;…``).

**Clamped-capacitance compensation.** The phase detector measures the current into a
piezo group against its voltage; that current is the clamped capacitance's plus the
motional branch's, and near resonance C0 dominates the phase, so the raw phase never
crosses zero where the mode resonates. With the group's voltage and current amplitudes
(``MEAS:VOLT?``, ``MEAS:CURR:AC?``) the tracker forms the admittance
``Y = (I/V) e^{jφ}``, removes ``jωC0`` and locks the *motional* admittance's phase at 0°
(positive below resonance, negative above).
"""

from __future__ import annotations

import cmath
import math
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from usmdrive.errors import UsageError, UsmdriveError
from usmdrive.host import DriveClient, DriveProtocolError
from usmdrive.host.client import frequency_command
from usmdrive.host.replies import parse_float, split_units
from usmdrive.ranges import range_point

#: the PWM clock the drive's period counter divides, Hz (PROTOCOL.md 6.4)
PWM_CLOCK_HZ = 100e6
#: one sample, one line: every reading of one instant in one response message
#: (PROTOCOL.md 2); the order is that of the sample's fields below
SAMPLE_QUERY = "MEAS:FREQ?;VOLT?;SPE?;PHAS?;CURR:AC?;:SYST:TIME?"
#: readings in one sample (units of SAMPLE_QUERY's message)
SAMPLE_UNITS = 6


class TrackingError(UsmdriveError):
    """A tracking run that gives no result (simulated time did not advance, say)."""


def motional_phase_deg(
    voltage_vpp: float, current_a: float, phase_deg: float, frequency_hz: float, c0_f: float
) -> float:
    """Phase of the motional branch's admittance, degrees (0 at resonance).

    Parameters
    ----------
    voltage_vpp : float
        Group voltage, V peak to peak.
    current_a : float
        Group current amplitude, A peak.
    phase_deg : float
        Current against voltage, degrees.
    frequency_hz : float
        Drive frequency, Hz.
    c0_f : float
        Clamped capacitance of the group, F.
    """
    if voltage_vpp <= 0.0:
        return 0.0
    y = current_a / (0.5 * voltage_vpp) * cmath.exp(1j * math.radians(phase_deg))
    y_motional = y - 1j * 2.0 * math.pi * frequency_hz * c0_f
    return math.degrees(cmath.phase(y_motional))


@dataclass
class TrackResult:
    """Metrics of one tracking run (``usmdrive track --json`` prints these).

    Attributes
    ----------
    method : str
        ``"phase"`` or ``"speed"``.
    duration_s : float
        How long it tracked, s.
    lock_time_s : float or None
        Time of the first sample inside the lock band (speed within ``lock_pct`` of
        the set point, or motional phase within ``lock_deg``), s; None if none was.
    speed_error_pct_max : float or None
        Speed tracker: the worst |speed error| of any sample from the lock on, % of the
        set point (excursions after the lock count).
    phase_error_deg_max : float or None
        The worst |motional phase| of any sample from the lock on, °.
    freq_final_hz, speed_final_rpm : float
        The last sample's produced frequency, Hz, and speed, rpm.
    pulled_out : bool
        Speed tracker: the speed fell below half the set point after the lock, or ended
        below it. Phase tracker: never locked, or the rotor lost half the speed it had
        at the lock.
    samples : list of dict
        Every sample: ``t`` (the drive's simulated time, ``SYST:TIME?``), ``elapsed_s``
        (whole tracker periods since the start), s; ``freq_hz``, ``speed_rpm``,
        ``voltage_vpp``, ``motional_phase_deg``.
    """

    method: str
    duration_s: float
    lock_time_s: float | None
    speed_error_pct_max: float | None
    phase_error_deg_max: float | None
    freq_final_hz: float
    speed_final_rpm: float
    pulled_out: bool
    samples: list[dict[str, float]] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, object]:
        out = asdict(self)
        out.pop("samples")
        return out


class _Tracker:
    """What both trackers share: the loop, the clock, the measurements."""

    method = ""

    def __init__(
        self,
        drive: DriveClient,
        *,
        c0_f: float,
        period_s: float = 0.02,
        virtual: bool = True,
        f_min: float = 40000.0,
        f_max: float = 60000.0,
        clock_hz: float = PWM_CLOCK_HZ,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not 0.0 < period_s <= 1.0:
            raise UsageError(f"tracker period must be in (0, 1] s, got {period_s}")
        if not clock_hz > f_max:
            raise UsageError(f"PWM clock must be above {f_max:g} Hz, got {clock_hz:g}")
        self.drive = drive
        self.c0_f = c0_f
        self.period_s = period_s
        self.virtual = virtual
        self.f_min, self.f_max = f_min, f_max
        self.clock_hz = clock_hz
        self._sleep = sleep
        self.frequency = drive.frequency()

    def counter_step(self, produced_hz: float, counts: int) -> float:
        """The frequency ``counts`` steps of the PWM's period counter above a produced one.

        The drive makes ``f_clk / N`` (PROTOCOL.md 6.4), so the neighbours of a produced
        frequency are known: ``f_clk / (N - counts)``. A request for exactly that is
        rounded by the drive to that count. It is computed as ``f N / (N - counts)``,
        the produced frequency scaled, so a drive whose clock is within ±50 % of
        ``clock_hz`` still moves by one step for ``counts = ±1``.

        Parameters
        ----------
        produced_hz : float
            A frequency the drive produces (``MEAS:FREQ?``), Hz.
        counts : int
            Steps of the counter; positive is up in frequency (a shorter period).

        Returns
        -------
        float
            The frequency to request, Hz.
        """
        n = round(self.clock_hz / produced_hz)
        return produced_hz * n / (n - counts)

    def _set(self, frequency: float) -> None:
        self.frequency = self._clamped(frequency)
        self.drive.set_frequency(self.frequency)

    def _clamped(self, frequency: float) -> float:
        return min(self.f_max, max(self.f_min, frequency))

    def _period(self, frequency: float | None) -> dict[str, float]:
        """Request ``frequency`` (None: keep it), let one period pass, take a sample.

        On a virtual clock through a :class:`DriveClient` this is one line and one
        response message (``FREQ f;:SYST:STEP p;:MEAS:FREQ?;…``); otherwise (a real
        clock, or a drive object that is not a client) one call each, in that order.
        """
        if self.virtual and isinstance(self.drive, DriveClient):
            first = None if frequency is None else frequency_command(frequency)
            message = self.drive.step_and_query(self.period_s, SAMPLE_QUERY, first=first)
            return self._sample([parse_float(unit) for unit in split_units(message)])
        if frequency is not None:
            self.drive.set_frequency(frequency)
        if self.virtual:
            self.drive.step(self.period_s)
        else:
            self._sleep(self.period_s)
        return self._sample(self.drive.query_floats(SAMPLE_QUERY))

    def _sample(self, values: list[float]) -> dict[str, float]:
        if len(values) != SAMPLE_UNITS:
            raise DriveProtocolError(
                f"a sample has {SAMPLE_UNITS} readings ({SAMPLE_QUERY}), got {values!r}"
            )
        f, volts, speed, phase, current, t = values
        return {
            "t": t,
            "freq_hz": f,
            "speed_rpm": speed,
            "voltage_vpp": volts,
            "motional_phase_deg": motional_phase_deg(volts, current, phase, f, self.c0_f),
        }

    def _stalled_clock(self, start_s: float, now_s: float) -> TrackingError:
        how = (
            "its SYST:STEP did not move it"
            if self.virtual
            else "the drive runs the virtual clock and needs SYST:STEP (track with --virtual)"
        )
        return TrackingError(
            f"simulated time did not advance ({start_s:g} s before the first "
            f"period, {now_s:g} s after it): {how}; no result"
        )

    def update(self, sample: dict[str, float]) -> float:  # pragma: no cover - abstract
        """The next frequency, Hz, from one sample of measurements."""
        raise NotImplementedError

    def run(self, duration_s: float) -> TrackResult:
        """Track for ``duration_s`` seconds (simulated on a virtual clock).

        Raises
        ------
        TrackingError
            The drive's simulated time did not advance over the first period (a
            virtual-clock drive tracked without stepping it, or a step refused): a
            run on a motor whose time stands still would report a lock it never had.
        """
        periods = max(1, math.ceil(duration_s / self.period_s - 1e-9))
        start_s = self.drive.time()
        samples = []
        # each period's new frequency goes out at the start of the next (with its step)
        requested: float | None = None
        for count in range(1, periods + 1):
            sample = self._period(requested)
            if count == 1 and not sample["t"] > start_s:
                raise self._stalled_clock(start_s, sample["t"])
            # whole periods from the integer count, so no float noise accumulates
            sample["elapsed_s"] = range_point(0.0, self.period_s, count)
            samples.append(sample)
            requested = self.frequency = self._clamped(self.update(sample))
        if requested is not None:
            self.drive.set_frequency(requested)  # the last period's answer, as every other
        return self._result(samples, duration_s)

    def _result(self, samples: list[dict[str, float]], duration_s: float) -> TrackResult:
        raise NotImplementedError  # pragma: no cover - abstract


class PhaseTracker(_Tracker):
    """Locks the motional admittance's phase at 0° (the mode's resonance).

    Corrections are proportional to the phase, start from the produced frequency, are
    at least one step of the PWM's period counter and are not made inside ``hold_deg``
    (one step moves the phase by a few degrees: inside it a step would only toggle).

    Parameters
    ----------
    gain_hz_per_deg : float
        Frequency correction per degree of motional phase, Hz/°.
    max_step_hz : float
        Largest correction per iteration, Hz.
    lock_deg : float
        |phase| within which the tracker counts as locked, °.
    hold_deg : float
        |phase| within which no correction is made, °.
    """

    method = "phase"

    def __init__(
        self,
        drive: DriveClient,
        *,
        gain_hz_per_deg: float = 3.0,
        max_step_hz: float = 150.0,
        lock_deg: float = 5.0,
        hold_deg: float = 2.0,
        **kw,
    ) -> None:
        super().__init__(drive, **kw)
        self.gain = gain_hz_per_deg
        self.max_step = max_step_hz
        self.lock_deg = lock_deg
        self.hold_deg = hold_deg

    def update(self, sample: dict[str, float]) -> float:
        # Positive motional phase: capacitive, below resonance: raise the frequency.
        phase = sample["motional_phase_deg"]
        if abs(phase) <= self.hold_deg:
            return self.frequency
        produced = sample["freq_hz"]
        step = max(-self.max_step, min(self.max_step, self.gain * phase))
        if step > 0.0:
            return max(self.counter_step(produced, 1), produced + step)
        return min(self.counter_step(produced, -1), produced + step)

    def _result(self, samples, duration_s) -> TrackResult:
        phases = [s["motional_phase_deg"] for s in samples]
        # Locked from the first sample inside the band; the error is the worst after it.
        lock = next((i for i, p in enumerate(phases) if abs(p) < self.lock_deg), None)
        after = phases[lock:] if lock is not None else []
        last = samples[-1]
        # pulled out: never locked, or the rotor lost half the speed it had at lock
        dropped = lock is None or min(s["speed_rpm"] for s in samples[lock:]) < (
            0.5 * samples[lock]["speed_rpm"]
        )
        return TrackResult(
            method=self.method,
            duration_s=duration_s,
            lock_time_s=samples[lock]["elapsed_s"] if lock is not None else None,
            speed_error_pct_max=None,
            phase_error_deg_max=max((abs(p) for p in after), default=None),
            freq_final_hz=last["freq_hz"],
            speed_final_rpm=last["speed_rpm"],
            pulled_out=dropped,
            samples=samples,
        )


class SpeedTracker(_Tracker):
    """Holds a speed set point by frequency, always from above resonance.

    It starts ``start_above_hz`` above the present frequency and sweeps down while the
    motor is slow. Far from the set point it corrects in proportion to the speed error
    (at least one counter step). Near it, it treats the frequency as what the PWM makes
    of it: a count of its period counter, whose neighbours are ``f²/f_clk`` (about
    23 Hz) away and move the speed by a few per cent on the flank. Of the present count
    and its two neighbours it keeps the one whose speed is predicted nearest the set
    point, from what one step was seen to do here (learned at every single step it
    takes), and moves only when that gains more than ``margin_pct``. The speed is then
    held within about half a step's effect; after a step its seen effect is what the
    prediction uses, so a step that did what was expected is not undone. It never goes below
    the resonance: when the motional phase shows the drive is within ``edge_deg`` of it
    (the pull-out edge of a loaded motor), it may only move up, and near the set point
    it does not step down onto a count whose phase it predicts past the edge (a set
    point the motor cannot reach there is then held at the edge, below it).

    Parameters
    ----------
    target_rpm : float
        Speed set point, rpm.
    gain_hz_per_rpm : float
        Frequency correction per rpm of speed error far from the set point, Hz/rpm.
    start_above_hz : float
        Where the sweep starts above the present frequency, Hz.
    sweep_hz : float
        Frequency step of the initial sweep, Hz.
    edge_deg : float
        Motional phase above which the drive counts as at the pull-out edge, °.
    lock_pct : float
        |speed error| within which the tracker counts as locked, % of the set point.
    margin_pct : float
        Least predicted improvement of |speed error| for a counter step, % of the set
        point (keeps the tracker still where two counts are about equally good).
    step_effect_pct : float
        What one counter step is assumed to do to the speed before one was seen, % of
        the set point.
    """

    method = "speed"

    def __init__(
        self,
        drive: DriveClient,
        *,
        target_rpm: float,
        start_above_hz: float = 1500.0,
        gain_hz_per_rpm: float = 15.0,
        sweep_hz: float = 50.0,
        edge_deg: float = -8.0,
        lock_pct: float = 2.0,
        margin_pct: float = 0.1,
        step_effect_pct: float = 3.0,
        **kw,
    ) -> None:
        super().__init__(drive, **kw)
        if target_rpm <= 0.0:
            raise UsageError(f"--target must be a positive speed, got {target_rpm}")
        self.target = target_rpm
        self.gain = gain_hz_per_rpm
        self.sweep = sweep_hz
        self.edge_deg = edge_deg
        self.lock_pct = lock_pct
        self.margin_pct = margin_pct
        self._set(self.frequency + start_above_hz)
        self.sweeping = True
        #: speed change per Hz of frequency here, % of target per Hz (learned as it goes;
        #: positive: the speed rises as the frequency falls toward resonance)
        self.slope_pct_per_hz = step_effect_pct / (self.frequency**2 / self.clock_hz)
        #: motional phase change per Hz, °/Hz (negative: the phase rises toward 0 as the
        #: frequency falls); None until a single step was seen
        self.phase_per_hz: float | None = None
        self._last: dict[str, float] | None = None

    def _error_pct(self, sample: dict[str, float]) -> float:
        return 100.0 * (sample["speed_rpm"] - self.target) / self.target

    def _learn(self, sample: dict[str, float]) -> None:
        """Learn what one step of the period counter did to the speed here."""
        last = self._last
        self._last = sample
        if last is None or self.sweeping:
            return
        f0, f1 = last["freq_hz"], sample["freq_hz"]
        if f0 == f1 or abs(f1 - f0) > 1.5 * f0 * f0 / self.clock_hz:
            return  # no step, or more than one: a coarse correction
        turned = (sample["motional_phase_deg"] - last["motional_phase_deg"]) / (f1 - f0)
        if turned < 0.0:
            self.phase_per_hz = turned
        moved = self._error_pct(sample) - self._error_pct(last)
        slope = -moved / (f1 - f0)
        if slope > 0.0:  # above resonance the speed rises as the frequency falls
            # believed at once, but at most twice or half the last belief: a sample
            # caught in a transient must not park the tracker a step off the set point
            old = self.slope_pct_per_hz
            self.slope_pct_per_hz = min(2.0 * old, max(0.5 * old, slope))

    def update(self, sample: dict[str, float]) -> float:
        self._learn(sample)
        error = self.target - sample["speed_rpm"]  # > 0: too slow, go toward resonance
        at_edge = sample["motional_phase_deg"] > self.edge_deg
        if self.sweeping:
            if error <= 0.05 * self.target or at_edge:
                self.sweeping = False
            else:
                return sample["freq_hz"] - self.sweep
        # Corrections start from the frequency the PWM produces, a count of its counter.
        produced = sample["freq_hz"]
        down, up = self.counter_step(produced, -1), self.counter_step(produced, 1)
        if at_edge:
            # never further down at the edge of pull-out: back off
            return max(up, produced + max(-self.gain * error, 0.0))
        e = self._error_pct(sample)
        down_effect = self.slope_pct_per_hz * (produced - down)  # % the speed rises
        # The count below is no option where its phase is predicted past the pull-out
        # edge: the edge's back-off would only send the drive up again (a set point
        # above what the motor gives at the edge toggled two counts at every sample).
        may_go_down = (
            self.phase_per_hz is None
            or sample["motional_phase_deg"] + self.phase_per_hz * (down - produced) <= self.edge_deg
        )
        if abs(e) > 1.5 * down_effect:
            # more than a step away: in proportion, at least one step
            step = -self.gain * error
            step = max(-4 * self.sweep, min(4 * self.sweep, step))
            if step > 0:
                return max(up, produced + step)
            return min(down, produced + step) if may_go_down else self.frequency
        # Near the set point: the count whose predicted speed is nearest it.
        options = [(abs(e - self.slope_pct_per_hz * (up - produced)), up)]
        if may_go_down:
            options.append((abs(e + down_effect), down))
        best, frequency = min(options)
        if best < abs(e) - self.margin_pct:
            return frequency
        return self.frequency

    def _result(self, samples, duration_s) -> TrackResult:
        errors = [self._error_pct(s) for s in samples]
        # Locked from the first sample inside the band; the error is the worst after it.
        lock = next((i for i, e in enumerate(errors) if abs(e) < self.lock_pct), None)
        after = errors[lock:] if lock is not None else []
        phases = [s["motional_phase_deg"] for s in samples[lock:]] if lock is not None else []
        last = samples[-1]
        dropped = (
            lock is not None and min(s["speed_rpm"] for s in samples[lock:]) < 0.5 * self.target
        )
        return TrackResult(
            method=self.method,
            duration_s=duration_s,
            lock_time_s=samples[lock]["elapsed_s"] if lock is not None else None,
            speed_error_pct_max=max((abs(e) for e in after), default=None),
            phase_error_deg_max=max((abs(p) for p in phases), default=None),
            freq_final_hz=last["freq_hz"],
            speed_final_rpm=last["speed_rpm"],
            pulled_out=dropped or last["speed_rpm"] < 0.5 * self.target,
            samples=samples,
        )
