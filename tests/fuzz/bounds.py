"""Speed bounds from the plant: what the rotor can reach at no load at given settings.

The bound is the time-domain plant itself (:func:`usmdrive.sweep.settle`) driven by
ideal sinusoids at the drive's settings and no brake, from rest to steady running,
then a further :data:`RIPPLE_S` of instantaneous speeds (the differential mode runs
with a visible ripple). A brake only slows the rotor, so a live drive at the same
settings must stay inside ``[min(0, lo), max(0, hi)]`` of those speeds, widened by
:data:`MARGIN` and :data:`SLACK_RPM` on the side the drive turns and by
:data:`REVERSE_RPM` on the other (a brake never drives).

Why the margin: the power chain delivers ``VOLT`` to within about 1 % (speed goes
nearly with amplitude), the motor warms by a few kelvin over a run and its resonance
falls by about 10 Hz/K (about 1 % of speed per kelvin on the flank), and the engine
steps with its own tolerances.
"""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.modes import Direction, Mode
from usmdrive.params import PlantParams
from usmdrive.plant import RPM_PER_RAD_S, Motor, ideal_drive
from usmdrive.sweep import settle

#: relative margin on the no-load speed
MARGIN = 0.10
#: absolute slack on the no-load speed, rpm
SLACK_RPM = 0.5
#: how far the speed may go against the direction the drive turns, rpm
REVERSE_RPM = 0.05
#: time of instantaneous speeds taken after settling, s
RIPPLE_S = 0.2


@dataclass(frozen=True)
class DriveKey:
    """What sets the no-load speed: the drive as the bridges make it."""

    mode: Mode
    direction: Direction
    frequency_hz: float  #: the produced frequency, Hz
    voltage_vpp: float
    phase_deg: float


class NoLoadSpeeds:
    """Cached no-load speed ranges of the plant, rpm.

    Parameters
    ----------
    plant : PlantParams
        The motor.
    """

    def __init__(self, plant: PlantParams) -> None:
        self._plant = plant
        self._cache: dict[DriveKey, tuple[float, float]] = {}

    def span(self, key: DriveKey | None) -> tuple[float, float]:
        """Lowest and highest instantaneous speed at steady no-load running, rpm."""
        if key is None or key.voltage_vpp <= 0.0:
            return (0.0, 0.0)
        if key not in self._cache:
            motor = Motor(self._plant)
            drive = ideal_drive(key.mode, key.frequency_hz, key.voltage_vpp, key.phase_deg,
                                key.direction, 0.0)
            mean, _, _, _ = settle(motor, drive)
            speeds = [mean]
            steps = 20
            for _ in range(steps):
                motor.advance(RIPPLE_S / steps, drive)
                speeds.append(motor.outputs(drive).speed_rad_s)
            self._cache[key] = (min(speeds) * RPM_PER_RAD_S, max(speeds) * RPM_PER_RAD_S)
        return self._cache[key]

    def allowed(self, keys: list[DriveKey | None]) -> tuple[float, float]:
        """Speeds a drive that ran at any of ``keys`` recently may show, rpm."""
        spans = [self.span(k) for k in keys]
        lo = min(s[0] for s in spans)
        hi = max(s[1] for s in spans)
        # A side counts as driven only beyond the reverse tolerance (ripple of a drive
        # that turns the other way is not driving).
        low = lo * (1.0 + MARGIN) - SLACK_RPM if lo < -REVERSE_RPM else -REVERSE_RPM
        high = hi * (1.0 + MARGIN) + SLACK_RPM if hi > REVERSE_RPM else REVERSE_RPM
        return low, high
