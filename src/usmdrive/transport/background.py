"""A server loop on a background thread: for tests and tools that host in-process."""

from __future__ import annotations

import os
import threading
from types import TracebackType

from usmdrive.transport.errors import TransportError
from usmdrive.transport.pty_port import PtyPort
from usmdrive.transport.pty_server import Handler, PtyServer, ServerStats, Tick


class BackgroundServer:
    """A :class:`PtyServer` on a fresh :class:`PtyPort`, its ``run()`` on a daemon thread.

    The handler and tick are then called from that thread only; the creator talks
    to the port as a host would. Signals are not handled (they reach only the main
    thread); use :func:`usmdrive.transport.serve_pty` for a serve command.

    Parameters
    ----------
    handler : Handler
        The command interpreter or a test double.
    tick : callable, optional
        The engine's time slice, see :class:`PtyServer`.
    link : str or Path, optional
        Stable symlink to the slave.
    **options
        Further keyword arguments of :class:`PtyServer` (``baud_timing``,
        ``output_limit``, ``read_chunk``).
    """

    def __init__(
        self,
        handler: Handler,
        *,
        tick: Tick | None = None,
        link: str | os.PathLike[str] | None = None,
        **options: object,
    ) -> None:
        port = PtyPort(link=link)
        try:
            self.server = PtyServer(port, handler, tick=tick, **options)  # type: ignore[arg-type]
        except BaseException:
            port.close()
            raise
        self.path = port.path
        self._thread = threading.Thread(
            target=self.server.run, name=f"pty {self.path}", daemon=True
        )
        self._thread.start()

    @property
    def stats(self) -> ServerStats:
        """The server's counters so far."""
        return self.server.stats

    def close(self, timeout: float = 10.0) -> None:
        """Stop the loop, wait for the thread (up to ``timeout`` s), release everything."""
        self.server.stop()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise TransportError(f"server loop on {self.path} did not stop in {timeout} s")
        self.server.close()

    def __enter__(self) -> BackgroundServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
