"""The laser velocimeter's ripple reading, kept with the firmware model that answers
``MEAS:SPE:RIPP?`` for it (the bench package imports the firmware model's readings, so
it cannot live there without a package import cycle)."""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

#: span of the velocimeter's ripple reading, s
RIPPLE_SPAN_S = 1.0


def peak_to_peak_pct(speeds: Sequence[float]) -> float:
    """Peak-to-peak over the magnitude of the mean of ``speeds`` (any one unit), %; 0 for
    no readings or a zero mean (a rotor at rest)."""
    if len(speeds) == 0:
        return 0.0
    mean = sum(speeds) / len(speeds)
    if mean == 0.0:
        return 0.0
    return 100.0 * (max(speeds) - min(speeds)) / abs(mean)


class SpeedRipple:
    """The velocimeter's ripple reading: peak-to-peak over mean of its speed readings
    over the last ``span_s`` seconds.

    Parameters
    ----------
    span_s : float
        Span of the readings kept, s.
    """

    def __init__(self, span_s: float = RIPPLE_SPAN_S) -> None:
        self.span_s = span_s
        self._readings: deque[tuple[float, float]] = deque()

    def clear(self) -> None:
        """Forget every reading (a reset)."""
        self._readings.clear()

    def record(self, time_s: float, speed_rpm: float) -> None:
        """Keep one speed reading (rpm) taken at ``time_s`` (s)."""
        if self._readings and time_s < self._readings[-1][0]:
            self._readings.clear()  # time went back: a reset of the engine
        self._readings.append((time_s, speed_rpm))
        while self._readings[0][0] < time_s - self.span_s:
            self._readings.popleft()

    def ripple_pct(self) -> float:
        """Peak-to-peak over mean of the readings kept, %; 0 for a rotor at rest or
        before any reading."""
        return peak_to_peak_pct([v for _, v in self._readings])
