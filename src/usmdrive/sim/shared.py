"""The engine shared between the thread that ticks it and the thread that serves the host.

Threading model (docs/decisions.md, "Replies that never wait for the engine"):

* Every change to the engine — a tick, a set command, a query that is not a pure read,
  a companion port's work (fault control, CAN frames) — runs *holding* it
  (:meth:`SharedEngine.holding`, one re-entrant lock), so two never interleave and set
  commands run strictly in the order the host sent them, each done before the next
  command of the stream is looked at.
* When a hold ends, a fresh :class:`~usmdrive.sim.snapshot.StateSnapshot` is
  published (one reference assignment) and the firmware's device errors raised
  during it are handed over to a queue the interpreter drains.
* The state queries of :data:`~usmdrive.sim.snapshot.SNAPSHOT_QUERIES` read the latest
  snapshot and never take the lock: with a tick under way they are answered as the
  last completed tick (or the last command) left the state. Since every set command
  publishes before it returns, a query always sees the sets before it.
"""

from __future__ import annotations

import threading
from collections import deque
from collections.abc import Iterator
from contextlib import AbstractContextManager, contextmanager

from usmdrive.protocol import Command
from usmdrive.protocol.status import ConditionRegister
from usmdrive.sim.engine import Engine
from usmdrive.sim.snapshot import SNAPSHOT_QUERIES, StateSnapshot, take_snapshot

__all__ = ["SharedEngine", "SnapshotInstrument"]


class SharedEngine:
    """An engine, its lock, its latest snapshot and its hand-over of device errors.

    Parameters
    ----------
    engine : Engine
        The engine; from now on touch it only holding this object.
    """

    def __init__(self, engine: Engine) -> None:
        self.engine = engine
        self._lock = threading.RLock()
        self._depth = 0
        #: holders waiting for the lock other than the engine thread (it yields to them)
        self.waiting = 0
        #: set each time a waiting holder got the lock
        self.handed = threading.Event()
        #: errors raised by the firmware, oldest first, for the interpreter
        self._raised: deque[tuple[int, str]] = deque()
        #: errors of the server itself (a failed tick, a failed log write), oldest first
        self._posted: deque[tuple[int, str]] = deque()
        self._snapshot = take_snapshot(engine)

    @property
    def snapshot(self) -> StateSnapshot:
        """The state as the last hold left it (immutable)."""
        return self._snapshot

    @contextmanager
    def holding(self, *, yielded_to: bool = True) -> Iterator[Engine]:
        """Hold the engine: no tick or other holder runs until this ends.

        Re-entrant. The outermost hold publishes a snapshot and hands the firmware's
        new device errors over as it ends. ``yielded_to`` (default) makes the engine
        thread let this holder in before its next tick; the engine thread itself passes
        False.
        """
        if yielded_to:
            self.waiting += 1  # only the serving thread counts, so no lost update
        self._lock.acquire()
        if yielded_to:
            self.waiting -= 1
            self.handed.set()
        self._depth += 1
        try:
            yield self.engine
        finally:
            self._depth -= 1
            try:
                if self._depth == 0:
                    self._publish()
            finally:
                self._lock.release()

    def _publish(self) -> None:
        self._raised.extend(self.engine.firmware.device_errors())
        self._snapshot = take_snapshot(self.engine)

    def post_error(self, code: int, text: str) -> None:
        """Queue an error of the server for the host (safe from any thread).

        The interpreter takes these before the firmware's, as it took them when they
        were pushed straight onto its queue."""
        self._posted.append((code, text))

    def take_errors(self) -> list[tuple[int, str]]:
        """The errors posted and raised since the last call, in queue order (taken
        away; safe without holding)."""
        out: list[tuple[int, str]] = []
        for source in (self._posted, self._raised):
            while source:
                out.append(source.popleft())
        return out


class SnapshotInstrument:
    """The interpreter's instrument: state queries from the snapshot, the rest held.

    Parameters
    ----------
    shared : SharedEngine
        The engine and its snapshot.
    """

    def __init__(self, shared: SharedEngine) -> None:
        self._shared = shared
        self._firmware = shared.engine.firmware

    def execute(self, command: Command) -> object | None:
        if command.query and command.id in SNAPSHOT_QUERIES:
            return self._shared.snapshot.answer(command)
        with self._shared.holding():
            return self._firmware.execute(command)

    def device_errors(self) -> list[tuple[int, str]]:
        return self._shared.take_errors()

    def condition_registers(self) -> tuple[ConditionRegister, ConditionRegister]:
        return self._firmware.condition_registers()

    def holding(self) -> AbstractContextManager[Engine]:
        """Hold the engine (the interpreter's status commands read the firmware's
        condition registers, which every tick updates)."""
        return self._shared.holding()
