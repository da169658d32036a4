"""The single-threaded loop that moves bytes between the pty and a command handler.

The server never interprets what it carries: bytes read from the host go to the
handler's ``feed``, whatever ``feed`` returns goes back to the host, and between
the two the engine gets bounded time slices through ``tick``.

Hang-ups: the server releases the port's own slave descriptor, so when the last open
of the port is gone the master polls ``POLLHUP`` and reads ``EIO``. That, and only
that, is a host leaving: a process that opens and closes the port while the host
holds it changes nothing. A :class:`HostPresence` thread watches for the hang-up even
while the loop is busy in a long line, so a new host that opens the port before the
loop looks does not hide it. When a host has left, the server tells the handler to
forget a partial line (``discard_input()``, if it has one), drops the replies still
queued for that host (and those already in the pty), and drops the replies of a line
that was still running when the host left: replies go only to the host that asked.
With no host, the master is parked in an edge-triggered epoll until a new host writes
(a level-triggered poll would report the hang-up again at once, for as long as no
host is there).
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import selectors
import time
from collections.abc import Callable
from contextlib import AbstractContextManager
from dataclasses import dataclass
from types import TracebackType
from typing import Protocol

from usmdrive.transport.errors import TransportError
from usmdrive.transport.outbuf import LF, OutputQueue
from usmdrive.transport.pacing import NOMINAL_BAUD, LinePacer
from usmdrive.transport.presence import HostPresence
from usmdrive.transport.pty_port import PtyPort

__all__ = ["Handler", "Hold", "PtyPort", "PtyServer", "ServerStats", "Tick"]

#: bytes read from the host per readiness event at most
DEFAULT_READ_CHUNK = 4096

#: unsent reply bytes held for a host that does not read, before old lines are dropped
DEFAULT_OUTPUT_LIMIT = 64 * 1024

#: one engine time slice: does bounded work, returns seconds until it is due again
Tick = Callable[[], float]

#: ``hold()``: a context that keeps state another thread shares still while it lasts
Hold = Callable[[], AbstractContextManager[object]]


class Handler(Protocol):
    """What the server feeds: bytes from the host in, reply bytes out.

    A handler may also have ``discard_input() -> None``, called when the host has
    left (the last open of the port is gone), to forget a partial line (the
    interpreter has it); it is optional.
    """

    def feed(self, data: bytes) -> bytes:
        """Consume host bytes (any split); return the reply bytes to send (may be empty)."""
        ...


@dataclass
class ServerStats:
    """Counters of one server's life.

    Attributes
    ----------
    bytes_in : int
        Bytes read from the host and fed to the handler.
    bytes_out : int
        Reply bytes written to the pty.
    dropped_lines : int
        Reply lines dropped because the host did not read them in time.
    ticks : int
        Engine time slices run.
    hangups : int
        Times the host left: the last open of the port was gone.
    discarded_bytes : int
        Reply or unsolicited bytes dropped because the host they were for had left,
        or no host had the port open.
    """

    bytes_in: int = 0
    bytes_out: int = 0
    dropped_lines: int = 0
    ticks: int = 0
    hangups: int = 0
    discarded_bytes: int = 0


_WAKE = "wake"
_PORT = "port"
_VACANT = "vacant"
_COMPANION = "companion"


class PtyServer:
    """Serve a handler on a :class:`PtyPort` with a ``selectors`` loop.

    Parameters
    ----------
    port : PtyPort
        The port to serve. The server owns it from now on and closes it in
        :meth:`close`.
    handler : Handler
        Gets every byte the host writes; its return value is written back.
    tick : callable, optional
        ``tick() -> float``: called whenever due; does a bounded slice of engine
        work and returns the seconds until it wants to run again (0 = as soon as
        possible; I/O is still served between two slices). The first call is due
        at once.
    baud_timing : bool
        Pace replies (and the handling of host bytes) to a 115200 baud 8N1 line,
        10 bits per byte, as the bench's RS232 link would.
    read_chunk : int
        Maximum bytes read from the host per readiness event.
    output_limit : int
        Maximum unsent reply bytes held before the oldest whole lines are dropped.
    reply_ends : bytes
        The bytes that end a reply in the protocol carried, each on its own (LF for
        SCPI; SLCAN ends a reply with CR or BEL): the output queue drops and keeps
        whole replies by them.
    baudrate : float
        Line rate for ``baud_timing``, bit/s.
    detect_hangup : bool
        Release the port's slave descriptor and notice when the host leaves (see the
        module notes). False keeps it held: hang-ups then pass unseen and a partial
        line or unread replies carry over to the next host.

    Notes
    -----
    An exception raised by ``handler.feed`` or ``tick`` ends :meth:`run` (the
    interpreter, not the transport, turns bad input into queued errors). Pacing
    waits go through ``select``, whose timeout has 1 ms resolution on Linux, so
    with ``baud_timing`` bytes leave in bursts of up to 16 (one UART FIFO), never
    faster on average than the line.
    """

    def __init__(
        self,
        port: PtyPort,
        handler: Handler,
        *,
        tick: Tick | None = None,
        baud_timing: bool = False,
        read_chunk: int = DEFAULT_READ_CHUNK,
        output_limit: int = DEFAULT_OUTPUT_LIMIT,
        reply_ends: bytes = LF,
        baudrate: float = NOMINAL_BAUD,
        detect_hangup: bool = True,
    ) -> None:
        if read_chunk < 1:
            raise ValueError("read_chunk must be at least 1 byte")
        self.port = port
        self._handler = handler
        self._tick = tick
        self._read_chunk = read_chunk
        self._output = OutputQueue(output_limit, reply_ends)
        self._stats = ServerStats()
        self._stop_requested = False
        self._closed = True  # until every resource below exists
        now = time.monotonic()
        self._next_tick = now
        self._tx_pacer = LinePacer(baudrate, now) if baud_timing else None
        self._rx_pacer = LinePacer(baudrate, now) if baud_timing else None
        self._selector = selectors.DefaultSelector()
        try:
            self._wake_r, self._wake_w = os.pipe()
        except OSError:
            self._selector.close()
            raise
        self._vacancy: select.epoll | None = None
        #: a poll of the master that does not wait, for hang-up probes
        self._probe: select.poll | None = None
        self._presence: HostPresence | None = None
        self._departures_seen = 0
        self._cut_seen = 0  # stream position where the last host that left ended
        self._closed = False
        self._interest = selectors.EVENT_READ
        self._host_present = True
        self._companions: list[PtyServer] = []
        try:
            os.set_blocking(self._wake_r, False)
            os.set_blocking(self._wake_w, False)
            self._selector.register(self._wake_r, selectors.EVENT_READ, _WAKE)
            self._selector.register(port.master_fd, self._interest, _PORT)
            if detect_hangup:
                self._vacancy = select.epoll()
                self._selector.register(self._vacancy.fileno(), selectors.EVENT_READ, _VACANT)
                port.release_slave()
                self._vacate()  # no host has opened the port yet
                self._presence = HostPresence(port.master_fd, self._wake)
        except BaseException:
            self.close()
            raise

    # -- public API -----------------------------------------------------------------

    @property
    def stats(self) -> ServerStats:
        """Counters so far (a copy)."""
        self._stats.dropped_lines = self._output.dropped_lines
        return ServerStats(**vars(self._stats))

    @property
    def host_present(self) -> bool:
        """False from a hang-up until a host writes (or is found when output is sent)."""
        return self._host_present

    @property
    def pending_output(self) -> int:
        """Reply bytes queued but not yet written to the pty."""
        return len(self._output)

    @property
    def wakeup_fd(self) -> int:
        """Write end of the loop's wake pipe (non-blocking): any byte written wakes ``select``.

        Given to ``signal.set_wakeup_fd`` so a signal wakes the loop even when the
        kernel delivers it to another thread (numpy's BLAS pool, for one).
        """
        if self._closed:
            raise TransportError("server is closed")
        return self._wake_w

    @property
    def stopping(self) -> bool:
        """True once :meth:`stop` has been called."""
        return self._stop_requested

    def stop(self) -> None:
        """Ask :meth:`run` to return; safe from a signal handler or another thread."""
        self._stop_requested = True
        self._wake()

    def _wake(self) -> None:
        # Safe from any thread and from a signal handler.
        if self._closed:
            return  # no loop to wake, and the pipe's descriptor number may be reused
        # A full pipe already wakes the loop.
        with contextlib.suppress(BlockingIOError):
            os.write(self._wake_w, b"\0")

    def send(self, data: bytes) -> None:
        """Queue bytes for the host that no host bytes asked for (unsolicited traffic).

        For handlers and ticks that talk first — a CAN adapter's received frames, say.
        Call it from the loop's own thread (the handler, the tick, or an engine
        observer run inside the tick), or, for a companion served with a ``hold``,
        from a thread inside that hold: the queue is not locked. With no host on the
        port the bytes are dropped and counted in ``ServerStats.discarded_bytes`` (a
        host that opened the port but has not written yet is found and gets them), and
        so are bytes sent as the server learns that the host has left (made for it).
        """
        if self._closed:
            raise TransportError("server is closed")
        if not data:
            return
        if self._catch_up() or (not self._host_present and not self._host_returned()):
            self._stats.discarded_bytes += len(data)  # nobody is there to read it
            return
        self._output.push(bytes(data))
        self._write_host()
        # Whatever did not fit waits for writability, which this loop's (or its
        # host loop's) select must now watch for.
        self._update_interest(time.monotonic())

    def add_companion(self, companion: PtyServer, *, hold: Hold | None = None) -> None:
        """Serve another server's port from this loop, on this thread.

        The companion's selector is itself a pollable descriptor (epoll/kqueue), so
        this loop wakes when the companion's port is readable, or writable with
        output queued, and then runs one non-blocking :meth:`poll` of it. A
        companion's own tick and baud pacing are not served (a control port or a
        CAN adapter needs neither); its :meth:`send` works from this thread. The
        companion stays owned by its creator, who closes it.

        ``hold``, if given, is entered around each poll of the companion: its handler
        changes state another thread shares (an engine ticked on its own thread), and
        that thread may call its :meth:`send` inside the same hold.
        """
        if self._closed or companion._closed:
            raise TransportError("server is closed")
        if companion is self or companion in self._companions:
            raise ValueError("companion already served")
        self._selector.register(
            companion._selector.fileno(),
            selectors.EVENT_READ,
            (_COMPANION, companion, hold or contextlib.nullcontext),
        )
        self._companions.append(companion)

    def run(self) -> None:
        """Serve until :meth:`stop` is called (returns at once if it already was)."""
        while not self._stop_requested:
            self.poll(None)

    def poll(self, timeout: float | None = 0.0) -> None:
        """Run one loop iteration: wait for I/O up to ``timeout`` s, serve it, tick if due.

        ``None`` waits until something happens (I/O, the next tick, a stop).
        """
        if self._closed:
            raise TransportError("server is closed")
        now = time.monotonic()
        wait = self._wait_budget(now, timeout)
        self._update_interest(now)
        for key, mask in self._selector.select(wait):
            if key.data == _WAKE:
                self._drain_wake()
                self._catch_up()  # the presence thread counted a departure, maybe
                continue
            if key.data == _VACANT:
                self._check_vacancy()
                continue
            if isinstance(key.data, tuple):
                _, companion, hold = key.data
                with hold():
                    if not companion._closed:
                        companion.poll(0.0)
                continue
            if mask & selectors.EVENT_READ:
                self._read_host()
            if mask & selectors.EVENT_WRITE and self._host_present:
                self._write_host()
        if self._tick is not None and time.monotonic() >= self._next_tick:
            delay = float(self._tick())
            self._stats.ticks += 1
            self._next_tick = time.monotonic() + max(0.0, delay)

    def close(self) -> None:
        """Close the selector, the wake pipe and the port; idempotent."""
        if self._closed:
            return
        self._closed = True
        with contextlib.suppress(TransportError):
            self._write_host()  # best effort: whatever fits without blocking
        self._companions.clear()
        if self._presence is not None:
            self._presence.close()  # before the master it polls is closed
        self._selector.close()
        if self._vacancy is not None:
            self._vacancy.close()
        os.close(self._wake_r)
        os.close(self._wake_w)
        self.port.close()

    def __enter__(self) -> PtyServer:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- loop internals -------------------------------------------------------------

    def _wait_budget(self, now: float, timeout: float | None) -> float | None:
        candidates = [] if timeout is None else [max(0.0, timeout)]
        if self._tick is not None:
            candidates.append(max(0.0, self._next_tick - now))
        if self._rx_pacer is not None and self._rx_pacer.allowance(now) == 0:
            candidates.append(self._rx_pacer.wait(now))
        if self._tx_pacer is not None and self._output and self._tx_pacer.allowance(now) == 0:
            candidates.append(self._tx_pacer.wait(now))
        if self._stop_requested:
            candidates.append(0.0)
        return min(candidates) if candidates else None

    def _update_interest(self, now: float) -> None:
        interest = 0
        if not self._host_present:
            pass  # the master is parked in the vacancy epoll
        elif self._rx_pacer is None or self._rx_pacer.allowance(now) > 0:
            interest |= selectors.EVENT_READ
        if (
            self._host_present
            and self._output
            and (self._tx_pacer is None or self._tx_pacer.allowance(now) > 0)
        ):
            interest |= selectors.EVENT_WRITE
        if interest == self._interest:
            return
        fd = self.port.master_fd
        if self._interest and interest:
            self._selector.modify(fd, interest, _PORT)
        elif interest:
            self._selector.register(fd, interest, _PORT)
        else:
            self._selector.unregister(fd)
        self._interest = interest

    def _drain_wake(self) -> None:
        try:
            while os.read(self._wake_r, 512):
                pass
        except BlockingIOError:
            pass

    def _read_host(self) -> None:
        count = self._read_chunk
        if self._rx_pacer is not None:
            count = min(count, self._rx_pacer.allowance(time.monotonic()))
            if count <= 0:
                return
        # The leaving host's last bytes, and its partial line, go before these.
        self._catch_up()
        try:
            data = self._read(count)
        except BlockingIOError:
            return
        except OSError as exc:
            if exc.errno == errno.EIO and self._vacancy is not None:
                # Every byte the host sent has been read: the last open is gone.
                self._port_left()
                self._vacate()
                return
            # With the port's own slave descriptor held open this cannot be a host
            # hanging up; it is a real fault of the pty.
            raise TransportError(f"reading the pty master failed: {exc}") from exc
        if not data:
            return
        if self._rx_pacer is not None:
            self._rx_pacer.spend(len(data), time.monotonic())
        self._stats.bytes_in += len(data)
        end = self._stats.bytes_in  # the stream position after these bytes
        self._note_sender()
        reply = self._handler.feed(data)
        self._catch_up()  # the line may have run for seconds
        if not reply:
            return
        if self._cut_seen >= end:
            # The host that sent these bytes left (before or while they ran): the
            # replies were for it, not for the next host.
            self._stats.discarded_bytes += len(reply)
            return
        self._output.push(bytes(reply))
        self._write_host()

    def _read(self, count: int) -> bytes:
        if self._presence is None:
            return os.read(self.port.master_fd, count)
        return self._presence.read(count)

    # -- hang-ups --------------------------------------------------------------------

    def _catch_up(self) -> bool:
        """Act on departures counted since the last call; True if that dropped what the
        leaving host had left (False also for one seen only after a new host came)."""
        if self._presence is None:
            return False
        departures, cut, late = self._presence.departed()
        if departures == self._departures_seen:
            return False
        self._departures_seen = departures
        if late:
            # A new host was there before this was seen: what is queued, in the pty or
            # half a line may be its own. Nothing is dropped (PROTOCOL.md section 1).
            self._stats.hangups += 1
            return False
        self._cut_seen = cut
        self._feed_leftovers()
        discard_input = getattr(self._handler, "discard_input", None)
        if callable(discard_input):
            discard_input()
        self._stats.discarded_bytes += self._output.clear()
        # Replies already in the pty but unread are as stale as the queued ones;
        # pyserial flushes them on open anyway, so failing here is not fatal. (The
        # flush's own open and close come after the departure was counted, while the
        # presence thread is not watching: they count as nothing.)
        with contextlib.suppress(TransportError):
            self.port.discard_to_host()
        self._stats.hangups += 1  # last: another thread watching it sees the work done
        return True

    def _feed_leftovers(self) -> None:
        """Run what the host that left sent before it closed; its replies go nowhere.

        The bytes up to the departure's cut: a next host's come after them.
        """
        assert self._presence is not None
        while (waiting := self._cut_seen - self._presence.position) > 0:
            try:
                data = self._presence.read(min(waiting, self._read_chunk))
            except OSError:  # EAGAIN, or EIO: nothing more
                return
            if not data:
                return
            self._stats.bytes_in += len(data)
            self._stats.discarded_bytes += len(self._handler.feed(data))

    def _port_left(self) -> None:
        """The loop itself saw the hang-up."""
        assert self._presence is not None
        self._presence.left()
        self._catch_up()

    def _note_sender(self) -> None:
        """Note the host whose bytes were just read.

        Bytes stay readable after their host closed the port: if no one has it open
        now, they are the last of a host that came and went unseen.
        """
        if self._presence is None:
            return
        if self._hung_up_now():
            self._presence.left()
        else:
            self._presence.arrived()

    def _hung_up_now(self) -> bool:
        """Whether no one has the port open (checked once, without waiting)."""
        if self._presence is None:
            return False  # the port holds its own slave descriptor
        if self._probe is None:
            # made once: the master's number never changes while the server lives
            self._probe = self._master_poll()
        try:
            events = self._probe.poll(0)
        except RuntimeError:  # another thread is in it (only the contract forbids that)
            events = self._master_poll().poll(0)
        return any(mask & select.POLLHUP for _, mask in events)

    def _master_poll(self) -> select.poll:
        probe = select.poll()
        probe.register(self.port.master_fd, select.POLLIN)
        return probe

    def _vacate(self) -> None:
        assert self._vacancy is not None
        if self._interest:
            self._selector.unregister(self.port.master_fd)
            self._interest = 0
        self._host_present = False
        # Edge-triggered: reported once per wake of the master (a host writing, a host
        # closing), not for as long as POLLHUP lasts.
        self._vacancy.register(self.port.master_fd, select.EPOLLIN | select.EPOLLET)

    def _check_vacancy(self) -> None:
        assert self._vacancy is not None
        events = self._vacancy.poll(0)
        self._catch_up()  # the last host's leftovers go before a new host is served
        if self._host_present:
            return
        if any(mask & select.EPOLLIN for _, mask in events) or self._host_returned():
            self._occupy()
            # Read now rather than a loop round later: the sooner the first bytes are
            # read, the less a fast reconnect can join them to the next host's.
            self._read_host()

    def _host_returned(self) -> bool:
        """Whether a host has the port open (checked once, without waiting)."""
        if self._hung_up_now():
            return False
        self._occupy()
        return True

    def _occupy(self) -> None:
        if self._host_present:
            return
        assert self._vacancy is not None
        self._vacancy.unregister(self.port.master_fd)
        self._host_present = True
        if self._presence is not None and not self._hung_up_now():
            self._presence.arrived()
        # Register the master now: a companion is polled only when its own selector
        # is ready, so waiting for the next poll could wait forever.
        self._update_interest(time.monotonic())

    def _write_host(self) -> None:
        if not self._host_present or (self._output and self._hung_up_now()):
            if self._host_present:
                self._port_left()  # gone before the loop saw it: the replies are its own
            self._stats.discarded_bytes += self._output.clear()
            return
        fd = self.port.master_fd
        while self._output:
            count = len(self._output)
            if self._tx_pacer is not None:
                count = min(count, self._tx_pacer.allowance(time.monotonic()))
                if count <= 0:
                    return
            chunk = self._output.peek(count)
            try:
                written = os.write(fd, chunk)
            except BlockingIOError:
                return
            except OSError as exc:
                if exc.errno == errno.EAGAIN:
                    return
                raise TransportError(f"writing the pty master failed: {exc}") from exc
            self._output.consume(written)
            self._stats.bytes_out += written
            if self._tx_pacer is not None:
                self._tx_pacer.spend(written, time.monotonic())
            if written < len(chunk):
                return
