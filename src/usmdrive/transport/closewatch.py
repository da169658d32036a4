"""Noticing every close of a pty slave by any process, through Linux inotify.

The master of a pty only sees a hang-up while no one has the slave open: a host that
closes the port and a new one that opens it a moment later, before the server polls,
leave no trace there. inotify reports each close of the device node as it happens,
whoever made it, so the server learns that a host left even when the next one has
already arrived. (It cannot tell which bytes came before the close, once they are
read together; see docs/robustness.md.)
"""

from __future__ import annotations

import ctypes
import errno
import os
import struct

from usmdrive.transport.errors import TransportError

#: inotify event bits (linux/inotify.h)
IN_CLOSE_WRITE = 0x00000008
IN_CLOSE_NOWRITE = 0x00000010
IN_Q_OVERFLOW = 0x00004000

#: struct inotify_event without its name: wd, mask, cookie, len
_EVENT = struct.Struct("iIII")
_READ_BYTES = 4096


class CloseWatch:
    """An inotify descriptor watching one path for closes.

    Parameters
    ----------
    path : str
        The file to watch (the pty slave device).

    Raises
    ------
    TransportError
        If inotify is not available or the path cannot be watched.
    """

    def __init__(self, path: str) -> None:
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            init, add_watch = libc.inotify_init1, libc.inotify_add_watch
        except (OSError, AttributeError) as exc:
            raise TransportError(f"inotify is not available: {exc}") from exc
        fd = init(os.O_NONBLOCK | os.O_CLOEXEC)
        if fd < 0:
            code = ctypes.get_errno()
            raise TransportError(f"inotify_init1 failed: {os.strerror(code)}")
        watch = add_watch(fd, os.fsencode(path), IN_CLOSE_WRITE | IN_CLOSE_NOWRITE)
        if watch < 0:
            code = ctypes.get_errno()
            os.close(fd)
            raise TransportError(f"cannot watch {path}: {os.strerror(code)}")
        self._fd = fd

    def fileno(self) -> int:
        """The inotify descriptor (readable when a close was reported)."""
        if self._fd < 0:
            raise TransportError("close watch is closed")
        return self._fd

    def drain(self) -> int:
        """Take every event reported so far; return how many closes they were.

        Consecutive closes may be merged into one event by the kernel, and an
        overflowed queue counts as one close: the count is "at least one" or zero.
        """
        closes = 0
        while True:
            try:
                data = os.read(self.fileno(), _READ_BYTES)
            except BlockingIOError:
                return closes
            except OSError as exc:
                if exc.errno == errno.EINTR:
                    continue
                raise TransportError(f"reading inotify events failed: {exc}") from exc
            offset = 0
            while offset + _EVENT.size <= len(data):
                _, mask, _, name_len = _EVENT.unpack_from(data, offset)
                offset += _EVENT.size + name_len
                if mask & (IN_CLOSE_WRITE | IN_CLOSE_NOWRITE | IN_Q_OVERFLOW):
                    closes += 1

    def close(self) -> None:
        """Close the inotify descriptor; idempotent."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
