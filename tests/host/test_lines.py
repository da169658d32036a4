"""LineReader: whole reply lines from a port read in chunks, the rest kept for later."""

from __future__ import annotations

import contextlib
import os
import threading
import time
from collections.abc import Iterator

import pytest
import serial

import usmdrive.host.lines as lines_module
from usmdrive.host import DriveClient
from usmdrive.host.errors import DriveConnectionError
from usmdrive.host.lines import LineReader, port_descriptor, write_port


class _CountingPort:
    """A port double holding ``data``: counts the reads and the bytes each asked for."""

    timeout = 0.01

    def __init__(self, data: bytes) -> None:
        self.data = bytearray(data)
        self.asked: list[int] = []

    @property
    def in_waiting(self) -> int:
        return len(self.data)

    def read(self, size: int = 1) -> bytes:
        self.asked.append(size)
        chunk = bytes(self.data[:size])
        del self.data[:size]
        return chunk

    def reset_input_buffer(self) -> None:
        self.data.clear()


def test_a_reply_is_read_in_one_call_not_byte_by_byte() -> None:
    reply = b"47505.93824228029;300.0;23.1;-12.5;0.41;12.3\n"
    port = _CountingPort(reply + b"1\n")
    lines = LineReader(port)  # type: ignore[arg-type]
    assert lines.readline(1.0) == reply[:-1]
    assert port.asked == [len(reply) + 2]
    # the second line was read with the first: it comes from the buffer, no read
    assert lines.readline(1.0) == b"1"
    assert port.asked == [len(reply) + 2]


def test_lines_split_across_chunks_and_several_in_one_chunk() -> None:
    with serial.serial_for_url("loop://", timeout=0.05) as link:
        lines = LineReader(link)
        link.write(b"25.")
        assert lines.readline(0.1) is None  # no line end yet: nothing returned
        assert lines.buffered == b"25."  # and the partial line is kept
        link.write(b"9;2.49\r\nFWD\n*")
        assert lines.readline(0.1) == b"25.9;2.49\r"  # the CR is the caller's to strip
        assert lines.readline(0.1) == b"FWD"
        assert lines.buffered == b"*"
        assert lines.has_unread()


def test_discard_drops_the_held_bytes_and_the_ports() -> None:
    with serial.serial_for_url("loop://", timeout=0.05) as link:
        lines = LineReader(link)
        link.write(b"late reply\nhalf")
        assert lines.readline(0.1) == b"late reply"
        link.write(b" more")
        assert lines.has_unread()
        lines.discard()
        assert not lines.has_unread()
        assert lines.buffered == b""
        link.write(b"own\n")
        assert lines.readline(0.1) == b"own"


def test_a_time_out_returns_none_without_losing_bytes() -> None:
    port = _CountingPort(b"")
    lines = LineReader(port)  # type: ignore[arg-type]
    assert lines.readline(0.0) is None
    port.data += b"10.0\n"
    assert lines.readline(0.0) == b"10.0"


class _ChunkedDrive(_CountingPort):
    """A port to a drive that answers ``TWO?`` with two lines in one chunk (a reply
    owed to nobody after the first), ``FAST?`` with ``1`` and an echo with its marker."""

    def __init__(self) -> None:
        super().__init__(b"")

    def write(self, data: bytes) -> int:
        for line in data.decode("ascii").splitlines():
            if line == "TWO?":
                self.data += b"mine\nnobody's\n"
            elif line == "FAST?":
                self.data += b"1\n"
            elif line.startswith(":SYST:ECHO? "):
                self.data += line.split()[1].encode("ascii") + b"\n"
        return len(data)

    def flush(self) -> None:
        pass


def test_a_line_held_in_the_buffer_is_never_the_next_querys_reply() -> None:
    drive = DriveClient.over(_ChunkedDrive(), check=False)  # type: ignore[arg-type]
    assert drive.query("TWO?") == "mine"
    # the second line came in the same chunk: held, not waiting in the port
    assert drive.serial.in_waiting == 0 and drive.lines.buffered == b"nobody's\n"
    assert drive.query("FAST?") == "1"  # the client resynchronised first
    assert drive.in_step


class _Pty:
    """A pty pair for a pyserial port on its slave; :meth:`hang_up` closes the master."""

    def __init__(self) -> None:
        self.master, self._slave = os.openpty()
        self.path = os.ttyname(self._slave)

    def hang_up(self) -> None:
        os.close(self.master)
        self.master = -1

    def close(self) -> None:
        os.close(self._slave)
        if self.master >= 0:
            self.hang_up()


@contextlib.contextmanager
def _pty() -> Iterator[_Pty]:
    pair = _Pty()
    try:
        yield pair
    finally:
        pair.close()


def test_a_pty_port_is_read_through_its_descriptor_in_chunks() -> None:
    with _pty() as pty, serial.Serial(pty.path, timeout=0.05) as link:
        assert port_descriptor(link) == link.fd
        lines = LineReader(link)
        os.write(pty.master, b"47505.9;1\nFW")
        assert lines.readline(1.0) == b"47505.9;1"
        assert lines.buffered == b"FW"  # the whole chunk was taken in one read
        assert lines.readline(0.05) is None and lines.buffered == b"FW"
        os.write(pty.master, b"D\n")
        assert lines.readline(1.0) == b"FWD"
        pty.hang_up()
        with pytest.raises(DriveConnectionError):
            lines.readline(1.0)  # the other side is gone
    assert port_descriptor(link) is None  # closed


def test_write_port_writes_a_pty_through_its_descriptor_and_a_url_through_pyserial() -> None:
    with _pty() as pty, serial.Serial(pty.path, timeout=0.05) as link:
        write_port(link, b"MEAS:SPE?\n" * 8)
        assert os.read(pty.master, 200) == b"MEAS:SPE?\n" * 8
    with serial.serial_for_url("loop://", timeout=0.05) as loop:
        write_port(loop, b"*IDN?\n")
        assert loop.read(6) == b"*IDN?\n"


class _Polls:
    """``select.poll`` that counts the waits of the pollers it makes."""

    def __init__(self, real: object) -> None:
        self.real = real
        self.waits = 0

    def __call__(self) -> object:
        counter = self
        poller = self.real()  # type: ignore[operator]

        class Counted:
            def register(self, fd: int, mask: int) -> None:
                poller.register(fd, mask)

            def poll(self, ms: float | None = None) -> list[tuple[int, int]]:
                counter.waits += 1
                return poller.poll(ms)

        return Counted()


@pytest.mark.parametrize(("spin_s", "waits"), [(1e-3, 0), (0.0, 1)])
def test_a_reply_already_there_is_taken_in_the_spin_without_sleeping_in_poll(
    monkeypatch: pytest.MonkeyPatch, spin_s: float, waits: int
) -> None:
    polls = _Polls(lines_module.select.poll)
    monkeypatch.setattr(lines_module.select, "poll", polls)
    with _pty() as pty, serial.Serial(pty.path, timeout=0.5) as link:
        lines = LineReader(link, spin_s=spin_s)
        os.write(pty.master, b"23.78\n")
        assert lines.readline(1.0) == b"23.78"
        assert polls.waits == waits  # with no spin, it sleeps in poll first


def test_a_reply_later_than_the_spin_is_read_after_sleeping_in_poll(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    polls = _Polls(lines_module.select.poll)
    monkeypatch.setattr(lines_module.select, "poll", polls)
    with _pty() as pty, serial.Serial(pty.path, timeout=0.5) as link:
        lines = LineReader(link, spin_s=1e-4)
        late = threading.Timer(0.05, os.write, (pty.master, b"late\n"))
        late.start()
        assert lines.readline(2.0) == b"late"
        assert polls.waits >= 1  # the spin ended and the read slept in poll
        late.join()
        pty.hang_up()
        with pytest.raises(DriveConnectionError):
            lines.readline(1.0)  # a port that is gone is still told apart from a quiet one


def test_a_port_timeout_shorter_than_the_spin_bounds_the_whole_wait() -> None:
    with _pty() as pty, serial.Serial(pty.path, timeout=0.02) as link:
        lines = LineReader(link, spin_s=5.0)  # far longer than the port's timeout
        start = time.perf_counter()
        assert lines.readline(0.0) is None  # one wait of the port's timeout
        assert time.perf_counter() - start < 1.0
