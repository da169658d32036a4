"""Debounced plausibility checks of the firmware: a condition held long enough is a fault."""

from __future__ import annotations

from dataclasses import dataclass

#: slack on the hold time, s (times are sums of control periods)
_SLACK_S = 1e-9


@dataclass
class Debounced:
    """A condition that must hold for ``hold_s`` before it is reported, once per outage.

    Attributes
    ----------
    hold_s : float
        How long the condition must hold, s.
    held_s : float
        How long it has held so far, s.
    reported : bool
        Reported and not yet re-armed (re-armed when the condition goes away).
    """

    hold_s: float
    held_s: float = 0.0
    reported: bool = False

    def update(self, dt: float, condition: bool) -> bool:
        """Advance ``dt`` seconds with the condition as given; True when newly reported."""
        if not condition:
            self.held_s = 0.0
            self.reported = False
            return False
        self.held_s += dt
        if self.reported or self.held_s < self.hold_s - _SLACK_S:
            return False
        self.reported = True
        return True

    @property
    def pending(self) -> bool:
        """The condition holds but has not been reported yet (its timer is running)."""
        return self.held_s > 0.0 and not self.reported

    def reset(self) -> None:
        """Forget the condition (``*RST``)."""
        self.held_s = 0.0
        self.reported = False
