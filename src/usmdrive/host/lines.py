"""Reply lines from a pyserial port, read in chunks through a line buffer of its own."""

from __future__ import annotations

import time

import serial

from usmdrive.host.errors import DriveConnectionError

#: the line end of every response message (PROTOCOL.md section 2)
LF = b"\n"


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
    """

    def __init__(self, link: serial.SerialBase) -> None:
        self.link = link
        self._buffer = bytearray()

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
        """What the port holds, or the first byte to arrive within its timeout."""
        try:
            try:
                waiting = self.link.in_waiting
            except AttributeError:  # a port URL without the count
                waiting = 0
            return self.link.read(waiting or 1)
        except (serial.SerialException, OSError) as exc:
            raise DriveConnectionError(f"reading from the port failed: {exc}") from exc
