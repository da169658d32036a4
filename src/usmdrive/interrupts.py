"""Ctrl-C as ``KeyboardInterrupt``, never raised inside numba's callbacks.

A compiled kernel that returns arrays calls back into Python while it boxes them
(``numba.core.serialize._numba_unpickle``). Python runs a signal's handler at the next
bytecode of whatever Python frame is running, so a Ctrl-C can raise its
``KeyboardInterrupt`` in that callback; numba's compiled code then sees an exception
it does not expect and raises ``SystemError`` instead, which no ``except
KeyboardInterrupt`` catches: a sweep interrupted there crashed with a traceback
instead of printing the rows it had computed. :func:`raise_interrupt` raises the
interrupt only from a stack without numba's frames; inside them it has the signal sent again a
millisecond later, by then (or at a later try) handled outside them.
"""

from __future__ import annotations

import signal
import threading
from types import FrameType

__all__ = ["DEFER_S", "install", "raise_interrupt"]

#: how long a signal that arrived inside numba's frames waits before it is sent again, s
DEFER_S = 1e-3


def _in_numba(frame: FrameType | None) -> bool:
    """Whether ``frame`` or a frame it was called from is numba's own Python code (a
    callback of compiled code, or numba compiling)."""
    while frame is not None:
        if str(frame.f_globals.get("__name__", "")).startswith("numba"):
            return True
        frame = frame.f_back
    return False


def _deliver_later(signum: int) -> None:
    # From another thread: the signal then reaches the main thread as a new one, which
    # Python handles at its next check. Sent from this thread (signal.raise_signal,
    # os.kill, _thread.interrupt_main) it would be handled at once, in this very stack.
    main = threading.main_thread().ident
    assert main is not None
    timer = threading.Timer(DEFER_S, signal.pthread_kill, (main, signum))
    timer.daemon = True
    timer.start()


def raise_interrupt(signum: int, frame: FrameType | None) -> None:
    """Raise ``KeyboardInterrupt`` here, or, inside numba's frames, a moment later.

    Parameters
    ----------
    signum : int
        The signal being handled (sent again when deferred).
    frame : frame or None
        The frame the handler interrupted (a signal handler's second argument).
    """
    if _in_numba(frame):
        _deliver_later(signum)
        return
    raise KeyboardInterrupt


def _handler(signum: int, frame: FrameType | None) -> None:
    raise_interrupt(signum, frame)


def install() -> None:
    """Make SIGINT raise ``KeyboardInterrupt`` by :func:`raise_interrupt`.

    Only in the main thread, and only over Python's default handler: a command that
    installs its own (``serve``, a grid run) replaces it while it runs.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        signal.signal(signal.SIGINT, _handler)
