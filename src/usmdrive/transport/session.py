"""Serving a handler on a fresh pty until a signal arrives: what ``usmdrive serve`` runs."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Sequence
from typing import TextIO

from usmdrive.transport.pty_port import PtyPort
from usmdrive.transport.pty_server import Handler, Hold, PtyServer, ServerStats, Tick
from usmdrive.transport.signals import install_signal_handlers


def serve_pty(
    handler: Handler,
    *,
    tick: Tick | None = None,
    link: str | os.PathLike[str] | None = None,
    baud_timing: bool = False,
    mode: int = 0o600,
    announce: TextIO | None = None,
    companions: Sequence[tuple[PtyServer, bool]] = (),
    on_server: Callable[[PtyServer], None] | None = None,
    companion_hold: Hold | None = None,
) -> ServerStats:
    """Open a pty, print its path, serve ``handler`` until SIGINT/SIGTERM, clean up.

    Parameters
    ----------
    handler : Handler
        The command interpreter (``feed(bytes) -> bytes``).
    tick : callable, optional
        The engine's time slice, see :class:`PtyServer`.
    link : str or Path, optional
        Stable symlink to the slave; refused if the path exists.
    baud_timing : bool
        Pace the line to 115200 baud 8N1.
    mode : int
        Permission bits of the slave device.
    announce : text stream, optional
        Where the port path goes, alone on one line, flushed at once (stdout by
        default, so a script can read it).
    companions : sequence of (PtyServer, bool)
        Further ports served from the same loop (a fault-injection control port, a CAN
        adapter), each with whether its path is announced: announced paths follow the
        main port's, one per line, in this order. The caller keeps ownership and
        closes them after this returns.
    on_server : callable, optional
        Called with the host port's server once it exists, before serving starts: for
        work that must see the loop (its :attr:`PtyServer.stopping` flag, or
        :meth:`PtyServer.send` from the tick).
    companion_hold : callable, optional
        Entered around each poll of a companion (see :meth:`PtyServer.add_companion`).

    Returns
    -------
    ServerStats
        The server's counters when it stopped.
    """
    out = sys.stdout if announce is None else announce
    port = PtyPort(link=link, mode=mode)
    try:
        server = PtyServer(port, handler, tick=tick, baud_timing=baud_timing)
    except BaseException:
        port.close()
        raise
    with server:
        for companion, _ in companions:
            server.add_companion(companion, hold=companion_hold)
        if on_server is not None:
            on_server(server)
        restore = install_signal_handlers(server)
        try:
            out.write(f"{port.path}\n")
            for companion, announced in companions:
                if announced:
                    out.write(f"{companion.port.path}\n")
            out.flush()
            server.run()
        finally:
            restore()
        return server.stats
