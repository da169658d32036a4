"""Ctrl-C as ``KeyboardInterrupt``, never raised inside numba's callbacks.

A compiled kernel calls back into Python as it loads from numba's cache and as it boxes
the arrays it returns (``numba.core.serialize._numba_unpickle``). Python runs a signal's
handler at the next bytecode of whatever Python frame is running, so a Ctrl-C can
raise its ``KeyboardInterrupt`` in that callback; numba's compiled code then raises
``SystemError`` instead (while boxing) or crashes the process (while loading), and no
``except KeyboardInterrupt`` runs: a sweep interrupted there lost the rows it had
computed. Under :func:`interrupts_deferred_from_numba` the interrupt is raised only from
a stack without numba's frames; inside them the signal is sent again a millisecond
later, by then (or at a later try) handled outside them. The import system's frames are
kept out the same way: a ``KeyboardInterrupt`` raised in its module locks' weakref
callback is printed as "Exception ignored" and lost (a ``usmdrive bench`` sent SIGINT
there ran to the end and exited 0). A Ctrl-C still pending when the command ends is
raised then, so none is lost.
"""

from __future__ import annotations

import contextlib
import signal
import threading
import time
from collections.abc import Iterator
from types import FrameType

__all__ = ["DEFER_S", "GIVE_UP_S", "interrupts_deferred_from_numba", "raise_interrupt"]

#: how long a signal that arrived inside numba's frames waits before it is sent again, s
DEFER_S = 1e-3
#: how long an interrupt waits for numba's frames at most before it is raised anyway
#: (only numba compiling a kernel runs that long), s
GIVE_UP_S = 5.0

_lock = threading.Lock()
#: monotonic time the pending interrupt first arrived, or None
_pending_since: float | None = None
_timer: threading.Timer | None = None
#: re-deliveries sent and not handled yet (one that comes after the interrupt was
#: raised by other means is dropped, not taken for a new Ctrl-C)
_in_flight = 0


#: modules of the import system (frozen: their frames carry these names)
_IMPORT_SYSTEM = frozenset({
    "importlib._bootstrap", "importlib._bootstrap_external",
    "_frozen_importlib", "_frozen_importlib_external",
})


def _in_unsafe_frames(frame: FrameType | None) -> bool:
    """Whether ``frame`` or a frame it was called from is numba's own Python code (a
    callback of compiled code, the pickling it runs, or numba compiling) or the import
    system's (where a raise may be swallowed, or leave a module half imported)."""
    while frame is not None:
        name = str(frame.f_globals.get("__name__", ""))
        if name == "numba" or name.startswith("numba.") or name in _IMPORT_SYSTEM:
            return True
        frame = frame.f_back
    return False


def _send_again() -> None:
    global _in_flight
    main = threading.main_thread().ident
    if main is None:
        return
    with _lock:
        if _pending_since is None:
            return  # raised meanwhile
        _in_flight += 1
    # From this thread the signal reaches the main thread as a new one, handled at its
    # next check; sent from the main thread itself (signal.raise_signal, os.kill,
    # _thread.interrupt_main) it would be handled at once, in the same stack.
    signal.pthread_kill(main, signal.SIGINT)


def raise_interrupt(signum: int, frame: FrameType | None) -> None:
    """Raise ``KeyboardInterrupt`` here, or, inside numba's or the import system's frames, a
    moment later.

    Parameters
    ----------
    signum : int
        The signal being handled (SIGINT).
    frame : frame or None
        The frame the handler interrupted (a signal handler's second argument).

    Raises
    ------
    KeyboardInterrupt
        Outside numba's frames, or once the interrupt has waited :data:`GIVE_UP_S`.
    """
    global _pending_since, _timer, _in_flight
    now = time.monotonic()
    with _lock:
        if _in_flight:
            _in_flight -= 1
            if _pending_since is None:
                return  # a re-delivery of an interrupt already raised
        since = now if _pending_since is None else _pending_since
        if _in_unsafe_frames(frame) and now - since < GIVE_UP_S:
            _pending_since = since
            if _timer is None or not _timer.is_alive():
                # one re-delivery at a time: a second Ctrl-C meanwhile is the same one
                _timer = threading.Timer(DEFER_S, _send_again)
                _timer.daemon = True
                _timer.start()
            return
        _pending_since = None
    raise KeyboardInterrupt


def _raise_if_pending() -> None:
    global _pending_since, _timer
    with _lock:
        pending, timer = _pending_since is not None, _timer
        _pending_since, _timer = None, None
    if timer is not None:
        timer.cancel()
    if pending:
        raise KeyboardInterrupt


@contextlib.contextmanager
def interrupts_deferred_from_numba() -> Iterator[None]:
    """SIGINT raises ``KeyboardInterrupt`` by :func:`raise_interrupt` for the duration.

    Only in the main thread, over Python's default handler or this one (a command that
    installs its own, ``serve`` or a grid run, replaces it while it runs). An interrupt
    still deferred when the block ends is raised as it ends. The handler stays
    installed afterwards: outside numba's frames it does what Python's own does, and it
    drops a re-delivery that comes after its interrupt was raised.
    """
    current = signal.getsignal(signal.SIGINT)
    if threading.current_thread() is not threading.main_thread() or current not in (
        signal.default_int_handler,
        raise_interrupt,
    ):
        yield
        return
    signal.signal(signal.SIGINT, raise_interrupt)
    try:
        yield
    finally:
        _raise_if_pending()
