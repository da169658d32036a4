"""Reply lines from a pyserial port, read in chunks through a line buffer of its own."""

from __future__ import annotations

import contextlib
import os
import select
import time

import serial

from usmdrive.host.errors import DriveConnectionError

#: the line end of every response message (PROTOCOL.md section 2)
LF = b"\n"
#: bytes asked of a port's descriptor per read, at most
READ_CHUNK = 4096
#: how long a read of a POSIX port's descriptor polls it without blocking before it
#: sleeps in ``poll``, s: a reply that comes within it is taken without the kernel's
#: wake-up of a sleeping reader (see docs/performance.md)
SPIN_S = 3e-4


def port_descriptor(link: serial.SerialBase) -> int | None:
    """The open descriptor of a pyserial POSIX port (non-blocking), or None for any
    other port (a URL such as ``loop://``, a double) or a closed one.

    Reading and writing it directly costs one system call for what pyserial's
    ``read``/``write`` do in three to six (a ``select`` before every read and after
    every write, a one-byte first read).
    """
    if not isinstance(link, serial.Serial) or not hasattr(link, "pipe_abort_read_r"):
        return None
    fd = getattr(link, "fd", None)
    return fd if isinstance(fd, int) and fd >= 0 and link.is_open else None


def write_port(link: serial.SerialBase, data: bytes) -> None:
    """Write ``data`` to ``link``: a POSIX port's descriptor takes what it has room for
    in one ``write``, pyserial's ``write`` the rest (waiting up to the port's write
    timeout) and everything for any other port.

    Raises what pyserial's ``write`` raises, and ``OSError`` from the descriptor.
    """
    fd = port_descriptor(link)
    if fd is not None:
        with contextlib.suppress(BlockingIOError):  # no room now: pyserial waits for it
            data = data[os.write(fd, data) :]
    if data:
        link.write(data)


class LineReader:
    """Whole lines from a serial port, read as many bytes at a time as have arrived.

    pyserial's ``read_until`` reads one byte per call; this reads what the port holds
    (``read(in_waiting or 1)``) and keeps what follows a line end for the next call.
    The bytes it holds are the port's: :meth:`has_unread` counts them with the port's,
    :meth:`discard` drops them with the port's.

    Parameters
    ----------
    link : serial.SerialBase
        An open pyserial port; its ``timeout`` bounds each wait for more bytes.
    spin_s : float
        On a POSIX port, how long each wait first tries the descriptor without blocking,
        s (at most the port's timeout; 0: it sleeps in ``poll`` at once). A reply that
        arrives within it is read without the kernel waking a sleeping reader, about
        half of a pty round trip on a 2-core machine; the spin yields the processor
        between tries. (Against a server thread in the same process each try also
        hands it the interpreter lock, so the spin may take longer in wall time.)
    """

    def __init__(self, link: serial.SerialBase, *, spin_s: float = SPIN_S) -> None:
        self.link = link
        #: how long each read polls without blocking first, s (0: it blocks at once)
        self.spin_s = spin_s
        self._buffer = bytearray()
        #: a poll of the port's descriptor (POSIX ports), kept with the descriptor's number
        self._poll: tuple[int, select.poll] | None = None

    @property
    def buffered(self) -> bytes:
        """Bytes read from the port that no line returned yet."""
        return bytes(self._buffer)

    def has_unread(self) -> bool:
        """Bytes are held or waiting in the port (a port without the count: held ones)."""
        if self._buffer:
            return True
        try:
            return self.link.in_waiting > 0
        except (serial.SerialException, OSError, AttributeError):
            return False

    def discard(self) -> None:
        """Drop every byte held and every byte waiting in the port."""
        self._buffer.clear()
        self.link.reset_input_buffer()

    def readline(self, seconds: float | None) -> bytes | None:
        """The next line without its LF, or None if none was complete in time.

        Parameters
        ----------
        seconds : float or None
            How long to wait for the line end, s (None: as long as it takes). Each
            wait for more bytes lasts at most the port's timeout, so a line whose bytes
            trickle in can take up to one port timeout longer, as with ``read_until``.

        Returns
        -------
        bytes or None
            The line (a CR before the LF is kept). None on time-out: the partial line
            stays held (:attr:`buffered`) until :meth:`discard` or the rest of it.

        Raises
        ------
        DriveConnectionError
            The port failed while reading.
        """
        buffer = self._buffer
        end = buffer.find(LF)
        if end < 0:
            deadline = None if seconds is None else time.monotonic() + seconds
            searched = len(buffer)
            while True:
                chunk = self._read_some()
                if chunk:
                    buffer += chunk
                    end = buffer.find(LF, searched)
                    if end >= 0:
                        break
                    searched = len(buffer)
                if deadline is not None and time.monotonic() >= deadline:
                    return None
        line = bytes(buffer[:end])
        del buffer[: end + 1]
        return line

    def _read_some(self) -> bytes:
        """What the port holds, or the first bytes to arrive within its timeout."""
        fd = port_descriptor(self.link)
        if fd is not None:
            return self._read_descriptor(fd)
        try:
            try:
                waiting = self.link.in_waiting
            except AttributeError:  # a port URL without the count
                waiting = 0
            return self.link.read(waiting or 1)
        except (serial.SerialException, OSError) as exc:
            raise DriveConnectionError(f"reading from the port failed: {exc}") from exc

    def _read_descriptor(self, fd: int) -> bytes:
        """What a POSIX port's descriptor holds, once readable within the port's timeout
        (b"" if it is not): reads without blocking for up to :attr:`spin_s`, then one
        ``poll`` for the rest of the timeout and one ``read``."""
        if self._poll is None or self._poll[0] != fd:
            poller = select.poll()
            poller.register(fd, select.POLLIN)
            self._poll = (fd, poller)
        timeout = self.link.timeout
        spin = self.spin_s if timeout is None else min(self.spin_s, timeout)
        try:
            chunk = self._spin(fd, spin)
            if chunk is None:
                # the spin took its share of the port's timeout; the poll waits the rest
                wait_ms = None if timeout is None else (timeout - max(spin, 0.0)) * 1e3
                if not self._poll[1].poll(wait_ms):
                    return b""
                chunk = os.read(fd, READ_CHUNK)
        except BlockingIOError:
            return b""  # taken by another reader of the port in between
        except OSError as exc:
            raise DriveConnectionError(f"reading from the port failed: {exc}") from exc
        if not chunk:
            # as pyserial: a device that is gone polls readable and reads nothing
            raise DriveConnectionError(
                "reading from the port failed: it reports readiness to read but returned "
                "no data (device disconnected?)"
            )
        return chunk

    def _spin(self, fd: int, seconds: float) -> bytes | None:
        """What the descriptor holds within ``seconds``, read without blocking (the
        descriptor is non-blocking, as pyserial opens it), or None if nothing came.

        Between tries it yields the processor, so a reply whose server needs this core
        is not held up by the wait for it.
        """
        if seconds <= 0:
            return None
        deadline = time.perf_counter() + seconds
        while True:
            # nothing yet reads as b"" (pyserial's VMIN 0) or EAGAIN; so does a port that
            # is gone, which the blocking poll after the spin then tells apart
            with contextlib.suppress(BlockingIOError):
                chunk = os.read(fd, READ_CHUNK)
                if chunk:
                    return chunk
            if time.perf_counter() >= deadline:
                return None
            os.sched_yield()
