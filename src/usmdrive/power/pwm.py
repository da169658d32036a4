"""FPGA PWM generator: period counter, four phase-shifted full-bridge channels, dead time.

Each channel drives one full bridge of two legs. Every leg is a 50 % square wave; the
bridge output is the difference of its legs, a three-level quasi-square wave whose pulse
width (the phase shift between the legs, in counts) sets the fundamental amplitude
``(4/pi) V_bus sin(pi w / N)``. Channel A's positive pulse is centred at count N/4 so its
fundamental is ``sin(theta)`` with theta = 2 pi count / N; B sits a quarter period earlier
(``cos``), A' and B' are shifted by phi. Registers are double-buffered: a write lands in the
shadow set and is latched at the next period start only.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from usmdrive.errors import UsageError
from usmdrive.modes import Direction, Mode

#: Channel order used everywhere in the power chain.
CHANNELS: tuple[str, ...] = ("A", "B", "Ap", "Bp")
N_CHANNELS = 4


class LegState(enum.Enum):
    """Gate state of one bridge leg over a segment of the period."""

    HIGH = "high"  #: high-side switch on
    LOW = "low"  #: low-side switch on
    DEAD = "dead"  #: both gates off (a body diode conducts, chosen by the current sign)


@dataclass(frozen=True)
class ChannelRegisters:
    """Registers of one full-bridge channel.

    Attributes
    ----------
    enabled : bool
        False holds both low-side switches on (output shorted, no switching).
    rise_a : int
        Count at which leg a turns high (it turns low half a period later).
    rise_b : int
        Count at which leg b turns high; ``(rise_b - rise_a) mod N`` is the pulse width.
    """

    enabled: bool
    rise_a: int
    rise_b: int

    def width_counts(self, period_counts: int) -> int:
        """Pulse width w (counts) of the positive half-wave, 0..N/2."""
        return (self.rise_b - self.rise_a) % period_counts


@dataclass(frozen=True)
class PwmRegisters:
    """The complete register set latched at a period start.

    Attributes
    ----------
    period_counts : int
        Period counter N: produced frequency ``f_clk / N``.
    dead_counts : int
        Dead time between complementary gates, clock counts.
    channels : tuple of ChannelRegisters
        A, B, A', B'.
    """

    period_counts: int
    dead_counts: int
    channels: tuple[ChannelRegisters, ...]

    def __post_init__(self) -> None:
        if self.period_counts < 8:
            raise UsageError(f"period_counts must be >= 8, got {self.period_counts}")
        if not 0 <= self.dead_counts < self.period_counts // 4:
            raise UsageError(f"dead_counts must be in 0..N/4, got {self.dead_counts}")
        if len(self.channels) != N_CHANNELS:
            raise UsageError(f"expected {N_CHANNELS} channels, got {len(self.channels)}")
        n = self.period_counts
        for ch in self.channels:
            if not (0 <= ch.rise_a < n and 0 <= ch.rise_b < n):
                count = ch.rise_a if not 0 <= ch.rise_a < n else ch.rise_b
                raise UsageError(f"register count {count} outside 0..{n - 1}")

    @property
    def half_counts(self) -> int:
        """Counts a leg stays high per period (N // 2)."""
        return self.period_counts // 2


def period_counts_for(frequency_hz: float, clock_hz: float) -> int:
    """Period counter for a requested frequency: ``round(f_clk / f)``."""
    if not frequency_hz > 0:
        raise UsageError(f"frequency must be positive, got {frequency_hz}")
    return max(8, round(clock_hz / frequency_hz))


def produced_frequency(period_counts: int, clock_hz: float) -> float:
    """Frequency actually produced for period counter N: exactly ``f_clk / N``, Hz."""
    return clock_hz / period_counts


def dead_counts_for(dead_time_s: float, clock_hz: float) -> int:
    """Dead time in whole clock counts (rounded up so it is never shorter than asked)."""
    return math.ceil(dead_time_s * clock_hz - 1e-9)


def width_for_fraction(fraction: float, period_counts: int) -> int:
    """Pulse width giving fundamental ``fraction`` of the full-width fundamental, counts."""
    if not 0.0 <= fraction <= 1.0:
        raise UsageError(f"amplitude fraction must be in 0..1, got {fraction}")
    return round(period_counts / math.pi * math.asin(fraction))


def channel_centres(mode: Mode, direction: Direction, phase_deg: float,
                     period_counts: int) -> tuple[float, ...]:
    """Positive-pulse centres (counts) of A, B, A', B' before trims."""
    n = period_counts
    shift = phase_deg / 360.0 * n  # sin(theta + phi) peaks phi earlier
    b_sign = direction.sign
    bp_sign = b_sign * (-1 if mode is Mode.DIFF else 1)
    # A = sin: centre N/4; B = +-cos: centre 0 or N/2.
    centre_b = 0.0 if b_sign > 0 else n / 2
    centre_bp = (0.0 if bp_sign > 0 else n / 2) - shift
    return (n / 4, centre_b, n / 4 - shift, centre_bp)


def channel_settings(
    mode: Mode,
    direction: Direction,
    pulse: float | int | Sequence[float | int],
    phase_deg: float,
    period_counts: int,
    *,
    dead_counts: int = 10,
    trim_counts: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
) -> PwmRegisters:
    """Registers for a drive setting (pure function; what the firmware model calls).

    Parameters
    ----------
    mode, direction : Mode, Direction
        Which bridges run, and the sign of B (REV flips B and B'; DIFF flips B').
    pulse : int, float or sequence of 4
        Pulse width: a Python ``int`` is counts (0..N/2); a ``float`` is the amplitude
        fraction of the full-width fundamental (0..1). One value or one per channel.
    phase_deg : float
        phi, the shift of A', B' against A, B, degrees.
    period_counts : int
        Period counter N.
    dead_counts : int
        Dead time, counts.
    trim_counts : sequence of 4 floats
        Per-channel delay of the pulse centre, counts (positive = later, a phase lag of
        ``360 trim / N`` degrees); the network feed-forward supplies it.

    Returns
    -------
    PwmRegisters
    """
    n = period_counts
    # a list or tuple first: the Sequence check is an ABC lookup, and the feed-forward
    # builds registers many times a pass
    if type(pulse) is list or type(pulse) is tuple or isinstance(pulse, Sequence):
        pulses = list(pulse)
    else:
        pulses = [pulse] * N_CHANNELS
    if len(pulses) != N_CHANNELS or len(trim_counts) != N_CHANNELS:
        raise UsageError("pulse and trim_counts need one value per channel (A, B, A', B')")
    stator, rotor = mode.drives_stator, mode.drives_rotor
    enabled = (stator, stator, rotor, rotor)
    channels = []
    for k, centre in enumerate(channel_centres(mode, direction, phase_deg, n)):
        value = pulses[k]
        if isinstance(value, bool):
            raise UsageError("pulse must be an int (counts) or a float (fraction)")
        width = value if isinstance(value, int) else width_for_fraction(float(value), n)
        if not 0 <= width <= n // 2:
            raise UsageError(f"pulse width {width} counts outside 0..{n // 2}")
        rise_a = round(centre + trim_counts[k] - width / 2.0) % n
        channels.append(_channel(enabled[k], rise_a, (rise_a + width) % n))
    return PwmRegisters(n, dead_counts, tuple(channels))


#: channel registers already made, by (enabled, rise_a, rise_b): they are immutable
#: values, and the feed-forward asks for the same few counts again and again
_CHANNELS: dict[tuple[bool, int, int], ChannelRegisters] = {}
#: entries past which :data:`_CHANNELS` starts afresh
_CHANNEL_CACHE = 4096


def _channel(enabled: bool, rise_a: int, rise_b: int) -> ChannelRegisters:
    """``ChannelRegisters(enabled, rise_a, rise_b)``, shared with earlier equal ones."""
    key = (enabled, rise_a, rise_b)
    channel = _CHANNELS.get(key)
    if channel is None:
        if len(_CHANNELS) >= _CHANNEL_CACHE:
            _CHANNELS.clear()
        channel = _CHANNELS[key] = ChannelRegisters(enabled, rise_a, rise_b)
    return channel


@dataclass(frozen=True)
class GateEdge:
    """One gate transition inside a period: ``count`` offset, gate name, new level."""

    count: int
    gate: str
    level: bool


def leg_gate_intervals(rise: int, half: int, period_counts: int,
                       dead_counts: int) -> tuple[tuple[int, int], tuple[int, int]]:
    """High-gate and low-gate on-intervals ``(start, stop)`` of one leg, counts mod N.

    The high gate is on over ``[rise + d, rise + half)``, the low gate over
    ``[rise + half + d, rise + N)``: a dead time ``d`` follows each nominal transition.
    """
    n = period_counts
    fall = (rise + half) % n
    return ((rise + dead_counts) % n, fall), ((fall + dead_counts) % n, rise)


def _on(interval: tuple[int, int], count: int, period_counts: int) -> bool:
    start, stop = interval
    length = (stop - start) % period_counts
    return (count - start) % period_counts < length


def leg_state(rise: int, regs: PwmRegisters, count: int) -> LegState:
    """Gate state of a leg with rise count ``rise`` at ``count`` of the period."""
    n = regs.period_counts
    return _state_in(leg_gate_intervals(rise, regs.half_counts, n, regs.dead_counts), count, n)


def _state_in(intervals: tuple[tuple[int, int], tuple[int, int]], count: int,
              n: int) -> LegState:
    """Gate state at ``count`` of a leg whose (high, low) gate intervals are given."""
    high, low = intervals
    if _on(high, count, n):
        return LegState.HIGH
    if _on(low, count, n):
        return LegState.LOW
    return LegState.DEAD


@dataclass(frozen=True)
class Segment:
    """A stretch of one period over which a bridge's gates do not change.

    Attributes
    ----------
    start : int
        First count of the segment within the period.
    length : int
        Length, counts.
    leg_a, leg_b : LegState
        Gate states of the two legs.
    """

    start: int
    length: int
    leg_a: LegState
    leg_b: LegState


def bridge_segments(channel: ChannelRegisters, regs: PwmRegisters) -> tuple[Segment, ...]:
    """Split one period into segments of constant gate state for one bridge."""
    n = regs.period_counts
    if not channel.enabled:
        return (Segment(0, n, LegState.LOW, LegState.LOW),)
    d, half = regs.dead_counts, regs.half_counts
    cuts = {0}
    for rise in (channel.rise_a, channel.rise_b):
        fall = rise + half
        cuts.update(c % n for c in (rise, rise + d, fall, fall + d))
    ordered = sorted(cuts)
    # each leg's gate intervals once (leg_state per cut would rebuild them every time)
    legs = [leg_gate_intervals(rise, half, n, d) for rise in (channel.rise_a, channel.rise_b)]
    out = []
    for k, start in enumerate(ordered):
        stop = ordered[k + 1] if k + 1 < len(ordered) else n
        out.append(Segment(start, stop - start, _state_in(legs[0], start, n),
                           _state_in(legs[1], start, n)))
    return tuple(out)


def gate_levels(channel: ChannelRegisters, regs: PwmRegisters, count: int) -> tuple[bool, ...]:
    """Gate levels (a_high, a_low, b_high, b_low) of a channel at ``count``."""
    if not channel.enabled:
        return (False, True, False, True)
    a = leg_state(channel.rise_a, regs, count)
    b = leg_state(channel.rise_b, regs, count)
    return (a is LegState.HIGH, a is LegState.LOW, b is LegState.HIGH, b is LegState.LOW)


@dataclass
class PwmGenerator:
    """The PWM block: a free-running period counter with double-buffered registers.

    The period that starts at tick ``period_start`` runs on ``registers``; a
    :meth:`write` lands in ``shadow`` and is latched when the next period starts.

    Parameters
    ----------
    clock_hz : float
        Counter clock, Hz.
    registers : PwmRegisters
        Register set of the first period (starting at tick 0).
    """

    clock_hz: float
    registers: PwmRegisters
    shadow: PwmRegisters = field(init=False)
    tick: int = field(init=False, default=0)
    period_start: int = field(init=False, default=0)
    period_index: int = field(init=False, default=0)
    started: bool = field(init=False, default=True)

    def __post_init__(self) -> None:
        self.shadow = self.registers

    @property
    def frequency_hz(self) -> float:
        """Frequency being produced now (active period counter), Hz; what ``FREQ?`` reports."""
        return produced_frequency(self.registers.period_counts, self.clock_hz)

    def write(self, registers: PwmRegisters) -> None:
        """Write the shadow registers; they take effect at the next period start."""
        self.shadow = registers

    def begin_period(self) -> PwmRegisters:
        """Start the period at ``period_start`` (latching the shadow set) if not yet started."""
        if not self.started:
            self.registers = self.shadow
            self.started = True
        return self.registers

    def end_period(self) -> None:
        """Run the counter to the end of the current period; the next one is not started."""
        self.begin_period()
        self.period_start += self.registers.period_counts
        self.tick = self.period_start
        self.period_index += 1
        self.started = False

    def end_periods(self, count: int) -> None:
        """End ``count`` periods that all run on the active registers (no latch between)."""
        if count < 1:
            return
        self.end_period()
        self.period_start += (count - 1) * self.registers.period_counts
        self.tick = self.period_start
        self.period_index += count - 1

    def advance(self, ticks: int) -> None:
        """Advance the counter by ``ticks`` clock cycles, latching at every period start."""
        if ticks < 0:
            raise UsageError("cannot advance the PWM counter backwards")
        target = self.tick + ticks
        while True:
            self.begin_period()
            if target < self.period_start + self.registers.period_counts:
                break
            self.end_period()
        self.tick = target

    @property
    def count(self) -> int:
        """Current value of the period counter, 0..N-1."""
        return self.tick - self.period_start

    def gates(self) -> tuple[tuple[bool, ...], ...]:
        """Gate levels (a_high, a_low, b_high, b_low) of every channel at the current tick."""
        regs = self.begin_period()
        return tuple(gate_levels(ch, regs, self.count) for ch in regs.channels)
