"""The thread that ticks a real-clock engine, beside the thread that serves the host.

It runs one engine tick per hold of the :class:`~usmdrive.sim.shared.SharedEngine`
(so a command waits for at most one tick), and between two ticks it sleeps until the
next one falls due. While it runs, the interpreter's switch interval is shortened:
the plant's compiled kernels release the GIL, but the Python between them holds it,
and the default 5 ms would let a tick's Python keep a waiting reply for that long.
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable

from usmdrive.sim.shared import SharedEngine

__all__ = ["SWITCH_INTERVAL_S", "EngineThread"]

#: the interpreter's switch interval while the engine thread runs, s. A reply gives the
#: GIL up at each read and write: with 50 us the serving thread took a median 230 us to
#: get it back from a ticking engine, with 10 us 70 us, but 10 us made the two threads
#: trade it so often on a loaded machine that the command rate fell and the engine once
#: lost 15 % against the wall clock
SWITCH_INTERVAL_S = 2e-5
#: longest the engine thread sleeps before it looks whether it must stop, s
STOP_POLL_S = 0.05
#: longest the engine thread waits for a holder it yields to, s
YIELD_WAIT_S = 5e-3


class EngineThread:
    """Runs ``tick`` holding ``shared`` until :meth:`stop`.

    Parameters
    ----------
    shared : SharedEngine
        The engine and its lock.
    tick : callable
        ``tick() -> float``: runs at most one engine tick and returns the wall seconds
        until the next is due (0: at once).
    on_failure : callable
        Called (from the engine thread) with an exception that escaped ``tick``; the
        thread ends after it, and the exception is kept in :attr:`failure`.
    """

    def __init__(
        self,
        shared: SharedEngine,
        tick: Callable[[], float],
        on_failure: Callable[[BaseException], None],
    ) -> None:
        self._shared = shared
        self._tick = tick
        self._on_failure = on_failure
        self._stopping = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved_interval: float | None = None
        self.failure: BaseException | None = None

    def start(self) -> None:
        """Start ticking (once)."""
        if self._thread is not None:
            raise RuntimeError("the engine thread was started already")
        self._saved_interval = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        # A daemon, so that a bug elsewhere never keeps the process alive; stop() joins.
        self._thread = threading.Thread(target=self._run, name="usmdrive-engine", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop after the tick under way and wait for the thread; idempotent."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join()
        if self._saved_interval is not None:
            sys.setswitchinterval(self._saved_interval)
            self._saved_interval = None

    @property
    def alive(self) -> bool:
        """The thread is running."""
        return self._thread is not None and self._thread.is_alive()

    def _run(self) -> None:
        shared = self._shared
        try:
            while not self._stopping.is_set():
                with shared.holding(yielded_to=False):
                    delay = float(self._tick())
                    # Cleared while still holding: a holder that gets the lock once it
                    # is released sets it after this, so its hand-over is never missed.
                    shared.handed.clear()
                if delay > 0.0:
                    # a plain sleep: an Event's timed wait builds a waiter lock each time
                    time.sleep(min(delay, STOP_POLL_S))
                elif shared.waiting:
                    # Behind the wall clock: a lock released and taken straight back
                    # would starve the serving thread, so let it in first.
                    shared.handed.wait(YIELD_WAIT_S)
        except BaseException as exc:  # ends the thread; kept for the caller to raise
            self.failure = exc
            self._on_failure(exc)
