"""When each periodic message falls due, in simulated time."""

from __future__ import annotations

from collections.abc import Mapping

from usmdrive.errors import UsageError

#: slack when comparing a due time with the engine's time, s (time is a whole number of
#: control periods; due times are multiples of the cycle time)
TIME_SLACK_S = 1e-9
#: instances of one message listed by one :meth:`BroadcastSchedule.due` at most; older
#: ones are skipped and counted (a schedule started long before the first call)
MAX_BURST = 1000


class BroadcastSchedule:
    """Cyclic messages, each due at whole multiples of its period from an origin.

    Instance ``k`` (1, 2, ...) of a message with period ``T`` is due at
    ``origin + k T``: the first one a full period after the origin.

    Parameters
    ----------
    periods_s : mapping of str to float
        Period of each message, s (> 0). Iteration order is the order in which
        messages due at the same instant are listed.
    origin_s : float
        Simulated time the schedule starts from, s.
    """

    def __init__(self, periods_s: Mapping[str, float], origin_s: float = 0.0) -> None:
        for name, period in periods_s.items():
            if not period > 0.0:
                raise UsageError(f"period of {name} must be positive, got {period}")
        self.periods_s = dict(periods_s)
        self._order = {name: k for k, name in enumerate(self.periods_s)}
        self.skipped = 0
        self.restart(origin_s)

    def restart(self, origin_s: float) -> None:
        """Start over from ``origin_s`` (simulated time went back, as on ``*RST``)."""
        self.origin_s = float(origin_s)
        self._sent = dict.fromkeys(self.periods_s, 0)

    def next_due(self, name: str) -> float:
        """Simulated time the next instance of ``name`` is due, s."""
        return self.origin_s + (self._sent[name] + 1) * self.periods_s[name]

    def due(self, time_s: float) -> list[tuple[float, str]]:
        """Every instance due by ``time_s`` and not listed before, as (due time, name).

        Sorted by due time, then by message order; each is listed once.
        """
        out: list[tuple[float, str]] = []
        for name, period in self.periods_s.items():
            sent = self._sent[name]
            last = int((time_s + TIME_SLACK_S - self.origin_s) // period)
            if last - sent > MAX_BURST:
                self.skipped += last - sent - MAX_BURST
                sent = last - MAX_BURST
            for k in range(sent + 1, last + 1):
                out.append((self.origin_s + k * period, name))
            self._sent[name] = max(sent, last)
        out.sort(key=lambda item: (item[0], self._order[item[1]]))
        return out
