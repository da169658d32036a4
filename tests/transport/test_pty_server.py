"""The server loop through a real pty: round trips, reconnects, raw bytes, bounds, ticks."""

from __future__ import annotations

import os
import select
import threading
import time

import pytest
import serial
from transport_doubles import (
    IDN_REPLY,
    EchoHandler,
    FloodHandler,
    ForgetfulIdnHandler,
    IdnHandler,
    SlowIdnHandler,
)

from usmdrive.transport import PtyPort, PtyServer, TransportError, open_fds


def _open_host(path: str, timeout: float = 2.0) -> serial.Serial:
    return serial.Serial(path, baudrate=115200, timeout=timeout)


def _new_fds(before: list[int], timeout_s: float = 2.0) -> list[int]:
    """This process's descriptors not open at ``before``, once none is left (or after
    the timeout): another thread of the run may hold one for a moment, and one it held
    at ``before`` may be gone since (not a leak); a leak stays."""
    deadline = time.monotonic() + timeout_s
    new = sorted(set(open_fds()) - set(before))
    while new and time.monotonic() < deadline:
        time.sleep(0.05)
        new = sorted(set(open_fds()) - set(before))
    return new


def _poll_until(server: PtyServer, done, rounds: int = 10_000) -> None:
    """Drive the loop in this thread until ``done()`` (bounded; no wall-clock waits)."""
    for _ in range(rounds):
        if done():
            return
        server.poll(0.05)
    raise AssertionError("condition not reached")


def test_idn_round_trip_through_pyserial(serve) -> None:
    served = serve(IdnHandler())
    with _open_host(served.path) as host:
        host.write(b"*IDN?\n")
        assert host.readline() == IDN_REPLY
        host.write(b"hello\r\n")
        assert host.readline() == b"hello\r\n"


def test_reopen_100_times_keeps_state_and_descriptor_count_flat(serve) -> None:
    handler = IdnHandler()
    served = serve(handler)
    with _open_host(served.path) as host:  # warm-up: lazy imports, selector internals
        host.write(b"*IDN?\n")
        assert host.readline() == IDN_REPLY
    before = open_fds()
    for cycle in range(100):
        with _open_host(served.path) as host:
            host.write(f"cycle {cycle}\n".encode())
            assert host.readline() == f"cycle {cycle}\n".encode()
    assert _new_fds(before) == []
    with _open_host(served.path) as host:
        host.write(b"*IDN?\n")
        assert host.readline() == IDN_REPLY
    assert served.stats.bytes_in == len(handler.received)


def test_host_closing_the_port_is_not_an_error_for_the_master() -> None:
    handler = EchoHandler()
    with PtyServer(PtyPort(), handler) as server:
        for _ in range(20):
            fd = os.open(server.port.path, os.O_RDWR | os.O_NOCTTY)
            os.write(fd, b"ab")
            os.close(fd)
            server.poll(0.0)  # would raise TransportError on EIO
        _poll_until(server, lambda: len(handler.received) >= 40)
        assert bytes(handler.received) == b"ab" * 20


def test_raw_line_passes_cr_lf_control_and_non_ascii_bytes_unchanged() -> None:
    # The host opens the slave without touching its settings, so only the port's
    # own raw mode stands between the bytes and the line discipline.
    handler = EchoHandler()
    payload = b"A\r\nB\r\x03\x04\x11\x13\x1a\x1c\x7f" + bytes(range(256))
    with PtyServer(PtyPort(), handler) as server:
        fd = os.open(server.port.path, os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, payload)
            _poll_until(server, lambda: len(handler.received) >= len(payload))
            assert bytes(handler.received) == payload
            echoed = bytearray()
            while len(echoed) < len(payload):
                echoed += os.read(fd, 4096)
            assert bytes(echoed) == payload
        finally:
            os.close(fd)
        # No echo: the handler saw the host's bytes only, never its own replies.
        server.poll(0.05)
        assert bytes(handler.received) == payload


def _read_now(fd: int) -> bytes:
    """What a host could read at once (pyserial leaves VMIN 0, so empty reads return b"")."""
    try:
        return os.read(fd, 4096)
    except BlockingIOError:
        return b""


def _wait_for_stat(served, name: str, count: int, rounds: int = 2_000) -> None:
    """Wait until the server's counter ``name`` reaches ``count`` (bounded)."""
    for _ in range(rounds):
        if getattr(served.stats, name) >= count:
            return
        time.sleep(0.005)
    raise AssertionError(f"server's {name} is {getattr(served.stats, name)}, expected {count}")


def _wait_for_hangups(served, count: int) -> None:
    _wait_for_stat(served, "hangups", count)


def test_host_vanishing_mid_line_leaves_nothing_for_the_next_host(serve) -> None:
    handler = ForgetfulIdnHandler()
    served = serve(handler)
    host = _open_host(served.path)
    host.write(b"*IDN?\n*ID")  # a reply the host never reads, then half a line
    host.close()
    _wait_for_hangups(served, 1)
    assert handler.discards >= 1
    assert served.stats.discarded_bytes + served.stats.bytes_out >= len(IDN_REPLY)
    fd = os.open(served.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)  # no flush on open
    try:
        assert _read_now(fd) == b"", served.stats  # the stale reply was flushed
        os.write(fd, b"*IDN?\n")
        ready, _, _ = select.select([fd], [], [], 5.0)
        assert ready
        assert os.read(fd, 100) == IDN_REPLY  # not "*ID*IDN?" echoed back
    finally:
        os.close(fd)


def test_an_open_and_close_by_another_process_is_not_the_host_leaving(serve) -> None:
    # What stty -F or a port probe does: open, no I/O, close, while the host holds the
    # port with half a line sent. Only the last close is the host leaving.
    handler = ForgetfulIdnHandler()
    served = serve(handler)
    with _open_host(served.path) as host:
        host.write(b"*ID")
        _wait_for_stat(served, "bytes_in", 3)
        for flags in (os.O_RDONLY, os.O_RDWR, os.O_WRONLY):
            os.close(os.open(served.path, flags | os.O_NOCTTY | os.O_NONBLOCK))
        with _open_host(served.path):  # a second host that comes and goes
            pass
        time.sleep(0.1)  # time for a wrong discard to happen
        host.write(b"N?\n")
        assert host.readline() == IDN_REPLY
    _wait_for_hangups(served, 1)
    assert handler.discards == 1  # the host's own close, at the end
    assert served.stats.hangups == 1


def test_a_new_host_never_gets_the_replies_of_a_line_its_predecessor_left_running(serve) -> None:
    # Host A's line runs for 1.5 s (the loop busy, holding the GIL); A closes at once
    # and B opens 0.3 s later, while it still runs, so the loop never sees the port
    # without a host. A's reply must not reach B.
    handler = SlowIdnHandler(1.5)
    served = serve(handler)
    leaving = _open_host(served.path)
    leaving.write(b"SLOW\n")
    _wait_for_stat(served, "bytes_in", 5)
    leaving.close()
    time.sleep(0.3)
    with _open_host(served.path, timeout=5.0) as arriving:
        arriving.write(b"*IDN?\n")
        assert arriving.readline() == IDN_REPLY
        assert handler.slow_lines == 1  # the line did finish
        arriving.write(b"*IDN?\n")
        assert arriving.readline() == IDN_REPLY
    assert served.stats.discarded_bytes >= len(SlowIdnHandler.SLOW_REPLY)


def test_an_overlapping_handover_is_one_host(serve) -> None:
    # The next host opens before the last one closes: the port was never without a
    # host, so nothing is discarded (a serial port has one host at a time).
    handler = ForgetfulIdnHandler()
    served = serve(handler)
    leaving = _open_host(served.path)
    leaving.write(b"*ID")
    _wait_for_stat(served, "bytes_in", 3)
    with _open_host(served.path) as arriving:
        leaving.close()
        arriving.write(b"N?\n")
        assert arriving.readline() == IDN_REPLY
        assert served.stats.hangups == 0
    _wait_for_hangups(served, 1)
    assert handler.discards == 1


def test_without_hangup_detection_a_partial_line_carries_over(serve) -> None:
    handler = ForgetfulIdnHandler()
    served = serve(handler, detect_hangup=False)
    host = _open_host(served.path)
    host.write(b"*ID")
    host.close()
    with _open_host(served.path) as host:
        host.write(b"\n*IDN?\n")  # a leading LF terminates whatever was left
        assert host.readline() == b"*ID\n"
        assert host.readline() == IDN_REPLY
    assert served.stats.hangups == 0
    assert handler.discards == 0


def test_every_close_of_the_last_host_is_one_hang_up(serve) -> None:
    served = serve(ForgetfulIdnHandler())
    for cycle in range(20):
        with _open_host(served.path) as host:
            host.write(b"*IDN?\n")
            assert host.readline() == IDN_REPLY
        _wait_for_hangups(served, cycle + 1)
    # Two hosts at once: only the last close is a hang-up.
    first, second = _open_host(served.path), _open_host(served.path)
    first.write(b"*IDN?\n")
    assert first.readline() == IDN_REPLY
    first.close()
    second.write(b"*IDN?\n")
    assert second.readline() == IDN_REPLY
    second.close()
    _wait_for_hangups(served, 21)
    time.sleep(0.05)
    assert served.stats.hangups == 21


def test_no_host_does_not_spin_the_loop() -> None:
    # POLLHUP lasts while no host has the port open; a level-triggered wait on it
    # would return at once, every time. poll(None) must sleep until the stop.
    with PtyServer(PtyPort(), EchoHandler()) as server:
        assert not server.host_present
        stopper = threading.Timer(0.3, server.stop)
        stopper.start()
        server.poll(None)
        stopper.join()
        assert server.stopping  # poll returned because of the stop, not a hang-up event


def test_unsolicited_output_is_dropped_without_a_host_and_sent_to_a_silent_one() -> None:
    with PtyServer(PtyPort(), EchoHandler()) as server:
        server.send(b"nobody\n")
        assert server.stats.discarded_bytes == len(b"nobody\n")
        fd = os.open(server.port.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        try:
            server.send(b"frame 1\n")  # the host listens but never wrote: found by probing
            assert server.host_present
            ready, _, _ = select.select([fd], [], [], 5.0)
            assert ready
            assert os.read(fd, 100) == b"frame 1\n"
        finally:
            os.close(fd)
        _poll_until(server, lambda: not server.host_present)
        assert server.stats.hangups == 1


def test_burst_of_one_megabyte_is_read_completely_in_bounded_chunks() -> None:
    class Counter:
        def __init__(self) -> None:
            self.sizes: list[int] = []

        def feed(self, data: bytes) -> bytes:
            self.sizes.append(len(data))
            return b""

    counter = Counter()
    burst = bytes(range(256)) * 4096
    with (
        PtyServer(PtyPort(), counter, read_chunk=1024) as server,
        _open_host(server.port.path) as host,
    ):
        writer = threading.Thread(target=host.write, args=(burst,))
        writer.start()
        _poll_until(server, lambda: sum(counter.sizes) >= len(burst), rounds=100_000)
        writer.join(timeout=10)
        assert sum(counter.sizes) == len(burst)
        assert max(counter.sizes) <= 1024
        assert server.stats.bytes_in == len(burst)


def test_echoed_burst_arrives_complete_and_in_order(serve) -> None:
    served = serve(EchoHandler())
    burst = b"".join(f"{i:06d},\xc3\xa9\n".encode("latin-1") for i in range(4000))
    with _open_host(served.path, timeout=5) as host:
        received = bytearray()
        reader = threading.Thread(
            target=lambda: received.extend(host.read(len(burst))), daemon=True
        )
        reader.start()
        host.write(burst)
        reader.join(timeout=20)
    assert bytes(received) == burst
    assert served.stats.dropped_lines == 0


def test_output_for_a_host_that_never_reads_is_bounded_by_dropping_whole_lines() -> None:
    line_bytes, limit, requests = 1000, 8192, 400
    with (
        PtyServer(PtyPort(), FloodHandler(line_bytes), output_limit=limit) as server,
        _open_host(server.port.path, timeout=0.5) as host,
    ):
        host.write(b"?" * requests)
        _poll_until(server, lambda: server.stats.bytes_in == requests)
        for _ in range(50):
            server.poll(0.0)
        stats = server.stats
        assert server.pending_output <= limit
        assert stats.dropped_lines > 0
        # Every reply byte is accounted for: written, still queued, or dropped whole.
        total = requests * line_bytes
        assert stats.bytes_out + server.pending_output + stats.dropped_lines * line_bytes == total
        # What the host does get are whole lines, never spliced ones.
        got = bytearray()
        while chunk := host.read(65536):
            got += chunk
            server.poll(0.0)
        lines = bytes(got).split(b"\n")
        assert lines[-1] == b""
        assert all(len(line) == line_bytes - 1 for line in lines[:-1])
        assert len(lines) - 1 == requests - server.stats.dropped_lines


def test_tick_runs_interleaved_with_io(serve) -> None:
    slices = []

    def tick() -> float:
        slices.append(1)
        return 0.0

    served = serve(IdnHandler(), tick=tick)
    with _open_host(served.path) as host:
        for _ in range(20):
            host.write(b"*IDN?\n")
            assert host.readline() == IDN_REPLY
    assert served.stats.ticks > 0
    assert len(slices) >= served.stats.ticks - 1


def test_tick_is_not_called_before_it_is_due() -> None:
    calls = []

    def tick() -> float:
        calls.append(1)
        return 3600.0

    with PtyServer(PtyPort(), EchoHandler(), tick=tick) as server:
        server.poll(0.0)
        server.poll(0.0)
        server.poll(0.01)
        assert calls == [1]
        assert server.stats.ticks == 1


def test_baud_timing_round_trip_is_byte_exact(serve) -> None:
    served = serve(IdnHandler(), baud_timing=True)
    with _open_host(served.path) as host:
        for _ in range(5):
            host.write(b"*IDN?\n")
            assert host.readline() == IDN_REPLY
        payload = bytes(range(32, 127)) * 4 + b"\n"
        host.write(payload)
        assert host.readline() == payload


def test_stop_wakes_a_loop_blocked_without_tick() -> None:
    with PtyServer(PtyPort(), EchoHandler()) as server:
        runner = threading.Thread(target=server.run)
        runner.start()
        server.stop()
        runner.join(timeout=10)
        assert not runner.is_alive()


def test_run_returns_at_once_after_stop_and_poll_refuses_after_close() -> None:
    server = PtyServer(PtyPort(), EchoHandler())
    server.stop()
    server.run()
    server.close()
    server.close()
    server.stop()  # harmless after close
    with pytest.raises(TransportError, match="closed"):
        server.poll(0.0)


def test_server_close_releases_every_descriptor(tmp_path) -> None:
    before = open_fds()
    for i in range(10):
        server = PtyServer(PtyPort(link=tmp_path / f"usm{i}"), IdnHandler(), tick=lambda: 0.0)
        with _open_host(server.port.path) as host:
            host.write(b"*IDN?\n")
            _poll_until(server, lambda: server.stats.bytes_out > 0)  # noqa: B023
            assert host.readline() == IDN_REPLY
        server.close()
        assert not (tmp_path / f"usm{i}").exists()
    assert open_fds() == before


@pytest.mark.slow
def test_baud_timing_is_never_faster_than_the_line(serve) -> None:
    # A lower bound only: 11520 bytes each way cannot take less than the line's
    # 1 s at 11520 bytes/s (minus one 16-byte burst); a loaded machine is only slower.
    served = serve(EchoHandler(), baud_timing=True)
    payload = b"x" * 11519 + b"\n"
    with _open_host(served.path, timeout=10) as host:
        start = time.perf_counter()
        host.write(payload)
        assert host.read(len(payload)) == payload
        elapsed = time.perf_counter() - start
    assert elapsed >= (len(payload) - 16) / 11520
