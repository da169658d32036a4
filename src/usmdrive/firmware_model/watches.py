"""Debounced plausibility checks of the firmware: a condition held long enough is a fault."""

from __future__ import annotations

from dataclasses import dataclass

#: slack on the hold time, s (times are sums of control periods)
_SLACK_S = 1e-9


@dataclass
class Debounced:
    """A condition that must hold for ``hold_s`` before it is reported, once per outage.

    The condition is observed at the end of each control tick; the time it has held is
    the time between the first observation that found it and the latest one, so a
    long tick right after the condition appears does not count as time it held.

    Attributes
    ----------
    hold_s : float
        How long the condition must hold, s.
    held_s : float
        How long it has held so far, s.
    seen : bool
        The condition held at the latest observation.
    reported : bool
        Reported and not yet re-armed (re-armed when the condition goes away).
    """

    hold_s: float
    held_s: float = 0.0
    seen: bool = False
    reported: bool = False

    def update(self, elapsed: float, condition: bool) -> bool:
        """Observe the condition ``elapsed`` s after the last observation.

        Returns True when it is newly reported.
        """
        if not condition:
            self.reset()
            return False
        if self.seen:
            self.held_s += elapsed
        self.seen = True
        if self.reported or self.held_s < self.hold_s - _SLACK_S:
            return False
        self.reported = True
        return True

    @property
    def pending(self) -> bool:
        """The condition holds but has not been reported yet (its timer is running)."""
        return self.seen and not self.reported

    def reset(self) -> None:
        """Forget the condition (it went away, or ``*RST``)."""
        self.held_s = 0.0
        self.seen = False
        self.reported = False
