"""Whether the host is still there: the pty's hang-up, watched from a thread of its own.

A host has left when the last open of the port is gone: the pty master then polls
``POLLHUP``. A process that opens and closes the port while the host holds it (a
port probe, ``stty -F``) is not the last close and is no departure. The serve loop
can be busy for seconds in one line (a long ``SYST:STEP``), and a new host that opens
the port meanwhile ends the hang-up before the loop would look. So while a host is
there a thread blocks in ``poll`` on the master, woken by the kernel at the hang-up
whatever the loop is doing. The limit: the hang-up is seen only if the thread runs
before a next host opens the port (microseconds on an idle machine, milliseconds on
a loaded one); a host that opens sooner is taken for the same host.

The loop observes the port too (a read that fails with ``EIO``, a probe before
writing). :class:`HostPresence` keeps one count of departures for both: each period
in which a host is there ends in at most one departure, so a hang-up that both see is
counted once. A departure is placed in the stream of bytes read (what was in the pty
when it was seen came before it), so the loop knows which bytes, and which replies,
were the leaving host's: not when it learnt of it, which can be seconds later.
"""

from __future__ import annotations

import contextlib
import fcntl
import os
import select
import struct
import termios
import threading
from collections.abc import Callable

from usmdrive.transport.errors import TransportError

#: poll bits meaning the master's other side is gone (or the descriptor is)
_GONE = select.POLLHUP | select.POLLERR | select.POLLNVAL


class HostPresence:
    """Departures of hosts from the port, kept by a watcher thread and the loop.

    Each departure is placed in the byte stream read from the port: the bytes read
    before its *cut* were sent by the host that left, those after by a host that came
    later. The loop reads the port through :meth:`read` so that the place is exact.

    Parameters
    ----------
    master_fd : int
        The pty master: polled by the thread, read only through :meth:`read`; it must
        stay open until :meth:`close` has returned.
    on_departure : callable
        Called from the thread when it counts a departure (wakes the loop); must not
        block or raise.

    Notes
    -----
    Starts with no host (the port was just made). The loop tells of hosts it finds
    (:meth:`arrived`) and hang-ups it sees (:meth:`left`); the thread watches only
    while a host is there, so an empty port costs no wake-ups.
    """

    def __init__(self, master_fd: int, on_departure: Callable[[], None]) -> None:
        self._master = master_fd
        self._on_departure = on_departure
        self._lock = threading.Lock()
        self._present = False
        self._period = 0  # +1 at every arrival
        self._departures = 0
        self._position = 0  # bytes read from the port so far
        self._cut = 0  # where the bytes of the host that left last end
        self._late = False  # the last departure was seen only after a new host came
        self._stopping = False
        try:
            self._signal = os.eventfd(0, os.EFD_NONBLOCK | os.EFD_CLOEXEC)
        except OSError as exc:
            raise TransportError(f"cannot make the presence watch's eventfd: {exc}") from exc
        self._thread = threading.Thread(
            target=self._watch, name=f"hang-up watch {master_fd}", daemon=True
        )
        self._thread.start()

    @property
    def present(self) -> bool:
        """Whether a host is there, as far as the thread and the loop have seen."""
        return self._present

    @property
    def position(self) -> int:
        """Bytes read from the port so far."""
        return self._position

    def departed(self) -> tuple[int, int, bool]:
        """``(departures, cut, late)``: hosts that left so far; the stream position
        (bytes read from the port) where the bytes of the last of them end; and whether
        that departure was seen only once a new host had the port open, when nothing
        tells the two hosts' bytes, replies and partial lines apart."""
        with self._lock:
            return self._departures, self._cut, self._late

    def read(self, count: int) -> bytes:
        """Read up to ``count`` bytes from the port (``os.read``, same errors)."""
        with self._lock:
            data = os.read(self._master, count)
            self._position += len(data)
        return data

    def arrived(self) -> None:
        """The loop found a host on the port (it wrote, or a probe found no hang-up)."""
        with self._lock:
            if self._present:
                return
            self._present = True
            self._period += 1
        self._poke()

    def left(self) -> None:
        """The loop found the port hung up (a read failed with ``EIO``, or bytes it just
        read have no host any more): the host that sent them has left."""
        with self._lock:
            if not self._end(self._period, late_possible=False) and self._position > self._cut:
                # Bytes came since the last departure from a host never seen: count it.
                self._count(*self._unread_and_vacant(), late_possible=False)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the thread and release the eventfd; idempotent."""
        if self._signal < 0:
            return
        self._stopping = True
        self._poke()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise TransportError(f"hang-up watch of fd {self._master} did not stop")
        os.close(self._signal)
        self._signal = -1

    def _end(self, period: int, *, late_possible: bool) -> bool:
        # Lock held. A hang-up seen for a period already ended (by the other observer)
        # is the same departure.
        if not self._present or period != self._period:
            return False
        if self._count(*self._unread_and_vacant(), late_possible=late_possible):
            self._period += 1  # the host there now is another one: watch it too
        else:
            self._present = False
        return True

    def _unread_and_vacant(self) -> tuple[int, bool]:
        # Counted first, then the hang-up checked: if no one has the port open after
        # the count, no one could have written the bytes counted but the leaving host.
        unread = self._unread()
        return unread, self._hung_up()

    def _count(self, unread: int, vacant: bool, *, late_possible: bool) -> bool:
        """Count a departure (lock held); True if it was seen late.

        The loop sees a hang-up as it happens; this thread, on a loaded machine, can
        run only once a new host has opened the port and written: its bytes are then
        in the pty too, and are taken as the new host's.
        """
        late = late_possible and not vacant
        self._departures += 1
        self._late = late
        self._cut = max(self._cut, self._position + (unread if vacant else 0))
        return late

    def _hung_up(self) -> bool:
        probe = select.poll()
        probe.register(self._master, 0)
        return any(mask & select.POLLHUP for _, mask in probe.poll(0))

    def _unread(self) -> int:
        try:
            raw = fcntl.ioctl(self._master, termios.FIONREAD, b"\0" * 4)
        except OSError:
            return 0
        return int(struct.unpack("i", raw)[0])

    def _poke(self) -> None:
        with contextlib.suppress(BlockingIOError):  # a full counter wakes the thread too
            os.eventfd_write(self._signal, 1)

    def _drain(self) -> None:
        with contextlib.suppress(BlockingIOError):
            os.eventfd_read(self._signal)

    def _watch(self) -> None:
        idle = select.poll()
        idle.register(self._signal, select.POLLIN)
        watching = select.poll()
        watching.register(self._signal, select.POLLIN)
        watching.register(self._master, 0)  # POLLHUP is reported whatever is asked
        while not self._stopping:
            with self._lock:
                period = self._period if self._present else None
            if period is None:
                idle.poll()
                self._drain()
                continue
            events = watching.poll()
            if self._stopping:
                return
            if any(fd == self._master and mask & _GONE for fd, mask in events):
                with self._lock:
                    counted = self._end(period, late_possible=True)
                if counted:
                    self._on_departure()
            self._drain()
