"""Stopping a server cleanly on SIGINT and SIGTERM."""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterable
from types import FrameType

from usmdrive.errors import UsageError
from usmdrive.transport.pty_server import PtyServer

#: the signals a serve command stops on
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


def install_signal_handlers(
    server: PtyServer, signals: Iterable[signal.Signals] = STOP_SIGNALS
) -> Callable[[], None]:
    """Make the given signals stop ``server`` (its loop then returns from ``run``).

    The handler calls :meth:`PtyServer.stop`. Python runs signal handlers in the
    main thread only, and the kernel may deliver a process signal to any thread
    (numpy's BLAS threads included), which leaves a main thread blocked in
    ``select`` asleep; so the server's wake pipe is also made the interpreter's
    ``signal.set_wakeup_fd``, written at C level from whichever thread the signal
    hits, and the loop wakes, runs the handler and returns.

    Parameters
    ----------
    server : PtyServer
        The server to stop.
    signals : iterable of signal.Signals
        Which signals; SIGINT and SIGTERM by default.

    Returns
    -------
    callable
        ``restore()`` puts the previous handlers back.

    Raises
    ------
    UsageError
        If called outside the main thread (Python only delivers signals there).
    """
    previous: dict[int, object] = {}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        server.stop()

    def restore_handlers() -> None:
        for signum, handler in previous.items():
            signal.signal(signum, handler)  # type: ignore[arg-type]

    previous_wakeup: int | None = None
    try:
        previous_wakeup = signal.set_wakeup_fd(server.wakeup_fd, warn_on_full_buffer=False)
        for signum in signals:
            previous[signum] = signal.signal(signum, on_signal)
    except ValueError as exc:
        restore_handlers()
        if previous_wakeup is not None:
            signal.set_wakeup_fd(previous_wakeup)
        raise UsageError(
            f"signal handlers can only be installed in the main thread: {exc}"
        ) from exc

    def restore() -> None:
        restore_handlers()
        signal.set_wakeup_fd(-1 if previous_wakeup is None else previous_wakeup)

    return restore
