"""How many control periods the engine's next tick spans (virtual clock only).

While nothing the firmware does depends on time — the ramp at its end, no mode change
pending, the registers held — and the motor ran steadily through the last tick, a tick
of several periods gives what the periods one by one would: the plant integrates with
its own adaptive steps, the sensors convert over the whole span, the last conversion
is what a poll reads, and the stall watch adds the span up. Anything moving falls back
to single periods; a soft start or stop runs in short ramp ticks.
"""

from __future__ import annotations

import bisect
import math
from typing import Protocol

from usmdrive.firmware_model import DriveSettings, RegisterChange
from usmdrive.power.pwm import period_counts_for
from usmdrive.sim.scenario import Scenario

#: control periods one tick may span while a soft start or stop is all that moves
RAMP_PERIODS = 10
#: control periods one tick may span in a quiet stretch of virtual time
MACRO_PERIODS = 200
#: relative speed change (rad/s floor of 1) one tick of a quiet stretch may span
QUIET_CHANGE = 1e-4


class SequencedFirmware(Protocol):
    """What the tick length depends on of the firmware."""

    @property
    def settings(self) -> DriveSettings:
        """The register file as the host wrote it."""
        ...

    def only_ramping(self) -> bool:
        """The soft start or stop is all that moves."""
        ...

    def quiescent(self) -> bool:
        """Nothing time-dependent is under way."""
        ...


def periods_to_breakpoint(scenario: Scenario, now_s: float, dt: float) -> int:
    """Periods of ``dt`` seconds until the scenario's next breakpoint after ``now_s``
    (a tick must not step over one), at most MACRO_PERIODS."""
    nxt = math.inf
    for profile in (scenario.load, scenario.ambient):
        if profile is not None:
            k = bisect.bisect_right(profile.times, now_s + 1e-12)
            if k < len(profile.times):
                nxt = min(nxt, profile.times[k])
    if nxt == math.inf:
        return MACRO_PERIODS
    return max(1, int((nxt - now_s) / dt + 1e-9))


class TickLengths:
    """The tick-length policy: single periods, ramp ticks, quiet macro-ticks.

    Parameters
    ----------
    dt : float
        Control period, s.
    clock_hz : float
        PWM clock, Hz (a frequency setting matters by the period count it gives).
    """

    def __init__(self, dt: float, clock_hz: float) -> None:
        self.dt = dt
        self.clock_hz = clock_hz
        self.reset()

    def reset(self) -> None:
        """As at power-on: the first tick is a single period."""
        #: the last tick kept its registers (or only trimmed them)
        self._held = False
        #: the soft start or stop was under way at the end of the last tick
        self._ramp_started = False
        #: relative speed change per period over the last tick that was not a trim
        self._speed_rate = 1.0
        #: the firmware's settings and their drive key as the last tick ran
        self._last_settings: object = None
        self._last_key: tuple = ()

    def hardware_changed(self) -> None:
        """A fault changed the hardware: the next tick is a single period."""
        self._held = False

    def drive_key(self, settings: DriveSettings) -> tuple:
        """The settings that decide the registers: period count, phase, amplitude, supply."""
        return (
            period_counts_for(settings.frequency_hz, self.clock_hz),
            settings.phase_deg,
            settings.voltage_vpp,
            settings.supply_on,
        )

    def periods(
        self, firmware: SequencedFirmware, now_s: float, settle_due_s: float | None, limit: int
    ) -> int:
        """How many control periods the next tick may span.

        Parameters
        ----------
        firmware : SequencedFirmware
            The firmware as it is before the tick.
        now_s : float
            Simulated time, s.
        settle_due_s : float or None
            Time by which the modulator's first look at a settled drive is due, s.
        limit : int
            Periods to the next scenario breakpoint.
        """
        settings = firmware.settings
        if settings is not self._last_settings and self.drive_key(settings) != self._last_key:
            # A command changed what the bridges make (FREQ, VOLT, PHAS, SYST:POW): the
            # chain's response is taken once per tick, so a long first tick would run it
            # on the motor's load at the old setting.
            return 1
        if firmware.only_ramping() and self._ramp_started:
            # The ramp is linear and the plant's voltages are interpolated linearly
            # across a tick, so a few periods per tick trace the same ramp.
            return min(RAMP_PERIODS, limit)
        if not (self._held and firmware.quiescent()):
            return 1
        if settle_due_s is not None:
            limit = min(limit, max(1, math.ceil((settle_due_s - now_s) / self.dt - 1e-9)))
        # Grow the tick as the motor settles: at most QUIET_CHANGE of relative speed
        # change per tick, judged by the last tick's rate of change.
        rate = self._speed_rate
        quiet = MACRO_PERIODS if rate <= 0.0 else int(QUIET_CHANGE / rate)
        return max(1, min(MACRO_PERIODS, quiet, limit))

    def ran(
        self,
        firmware: SequencedFirmware,
        periods: int,
        change: RegisterChange,
        speed_before: float,
        speed_after: float,
    ) -> None:
        """Take note of a tick of ``periods`` periods that moved the registers by
        ``change`` and the rotor's speed from ``speed_before`` to ``speed_after`` (rad/s).

        A trim of the amplitude loop moves the voltage by about a count: the plant
        integrated the motor's answer inside the tick and the chain's response, taken
        with the motor's admittance at the tick's start, holds for it, so the next ticks
        keep the length the drift before allowed.
        """
        trimmed = change is RegisterChange.TRIMMED
        self._held = change is RegisterChange.HELD or trimmed
        self._ramp_started = firmware.only_ramping()
        if not trimmed:
            self._speed_rate = abs(speed_after - speed_before) / (abs(speed_after) + 1.0) / periods
        settings = firmware.settings
        if settings is not self._last_settings:  # a command wrote them
            self._last_settings = settings
            self._last_key = self.drive_key(settings)
