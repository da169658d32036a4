"""Diagnostics that never block or kill the process writing them.

A server's notes for people (``usmdrive: fault …``, a model failure, the final
statistics) go to stderr, and stderr may be a pipe nobody reads (it fills at 64 KiB
and a blocking write then stops the whole server), a pipe whose reader is gone
(``EPIPE``), a file on a full disk (``ENOSPC``) or not open at all. :class:`Diagnostics`
writes a line only when the descriptor can take it at once (``poll`` for ``POLLOUT``,
lines of at most ``PIPE_BUF`` bytes, which a pipe takes whole or not at all), drops
and counts every line it cannot write, and says how many were dropped as soon as it
can write again (and in :meth:`Diagnostics.close`).

:class:`DiagnosticStream` is a text stream over it, to stand in for ``sys.stderr``
while a server runs, so that ``logging``'s last-resort handler and ``warnings`` are
kept from blocking as well.
"""

from __future__ import annotations

import contextlib
import io
import os
import select
import threading

#: longest line written, bytes (at most PIPE_BUF: a pipe takes it whole or not at all)
MAX_LINE = 1024


class Diagnostics:
    """Non-blocking line writer on a descriptor (stderr by default).

    Parameters
    ----------
    fd : int
        Descriptor to write to; if it is not open, ``/dev/null`` is opened onto it,
        so that no descriptor opened later (a pty master) can take its number and
        receive the notes.

    Attributes
    ----------
    dropped : int
        Lines not written so far (the descriptor could not take them at once).
    written : int
        Lines written.
    """

    def __init__(self, fd: int = 2) -> None:
        self.fd = fd
        self.dropped = 0
        self.written = 0
        self._unannounced = 0  # dropped lines not yet told about
        self._pending = b""  # the rest of a line a short write cut off
        # The engine thread notes too (a failed tick, a failed log write).
        self._lock = threading.RLock()
        try:
            os.fstat(fd)
        except OSError:
            null = os.open(os.devnull, os.O_WRONLY)
            if null != fd:
                os.dup2(null, fd)
                os.close(null)

    def _writable(self) -> bool:
        probe = select.poll()
        probe.register(self.fd, select.POLLOUT)
        try:
            events = probe.poll(0)
        except OSError:
            return False
        return any(
            mask & select.POLLOUT and not mask & (select.POLLERR | select.POLLNVAL)
            for _, mask in events
        )

    def _put(self, data: bytes) -> bool:
        """Write ``data`` (≤ :data:`MAX_LINE` bytes) if it goes at once; keep a short
        write's rest in ``_pending``."""
        if not self._writable():
            return False
        try:
            written = os.write(self.fd, data)
        except OSError:
            return False  # EAGAIN, EPIPE, ENOSPC, EBADF, EIO, EINTR: the line is lost
        self._pending = data[written:]
        return True

    def _flush_pending(self) -> bool:
        if self._pending:
            return self._put(self._pending) and not self._pending
        return True

    def line(self, text: str) -> bool:
        """Write one line (a newline is added; cut to :data:`MAX_LINE` bytes).

        Returns
        -------
        bool
            Whether the line was written (else it was dropped and counted).
        """
        with self._lock:
            return self._line(text)

    def _line(self, text: str) -> bool:
        if not self._flush_pending() or not self._announce():
            return self._drop()
        data = text.encode("utf-8", "replace")[: MAX_LINE - 1] + b"\n"
        if not self._put(data):
            return self._drop()
        self.written += 1
        return True

    def _drop(self) -> bool:
        self.dropped += 1
        self._unannounced += 1
        return False

    def _announce(self) -> bool:
        if not self._unannounced:
            return True
        note = (
            f"usmdrive: {self._unannounced} diagnostic lines dropped (stderr could not take them)\n"
        ).encode("ascii")
        if not self._put(note):
            return False
        self._unannounced = 0
        return True

    def close(self) -> None:
        """Say how many lines were dropped, if any and if stderr takes it now."""
        if self._flush_pending():
            if self.dropped and not self._unannounced:
                self._put(
                    f"usmdrive: {self.dropped} diagnostic lines dropped in all\n".encode("ascii")
                )
            else:
                self._announce()


class DiagnosticStream(io.TextIOBase):
    """A text stream whose complete lines go through a :class:`Diagnostics`.

    For ``sys.stderr`` while a server runs: text is held until its newline (at most
    :data:`MAX_LINE` characters of a line without one), then written or dropped and
    counted, never waited for.
    """

    def __init__(self, diagnostics: Diagnostics) -> None:
        super().__init__()
        self.diagnostics = diagnostics
        self._partial = ""

    def writable(self) -> bool:
        return True

    def write(self, text: str) -> int:
        self._partial += text
        *lines, self._partial = self._partial.split("\n")
        for line in lines:
            self.diagnostics.line(line)
        if len(self._partial) > MAX_LINE:
            self.diagnostics.line(self._partial)
            self._partial = ""
        return len(text)

    def flush(self) -> None:
        """Complete lines are already written; a partial one waits for its newline."""

    def fileno(self) -> int:
        return self.diagnostics.fd

    def isatty(self) -> bool:
        with contextlib.suppress(OSError):
            return os.isatty(self.diagnostics.fd)
        return False
