"""Companion ports served from one loop: a second pty answered on the same thread."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Iterator

import pytest
import serial
from transport_doubles import IDN_REPLY, EchoHandler, IdnHandler

from usmdrive.transport import PtyPort, PtyServer, TransportError


def _poll_until(server: PtyServer, done, rounds: int = 2_000) -> None:
    for _ in range(rounds):
        if done():
            return
        server.poll(0.05)
    raise AssertionError("condition not reached")


def _round_trip(main: PtyServer, path: str, line: bytes) -> bytes:
    """Write ``line`` to the port at ``path``, serve ``main`` until a whole reply line."""
    with serial.Serial(path, timeout=0) as host:
        host.write(line)
        received = bytearray()

        def got_line() -> bool:
            received.extend(host.read(128))
            return received.endswith(b"\n")

        _poll_until(main, got_line)
    return bytes(received)


def test_companion_port_is_answered_by_the_main_loop() -> None:
    with PtyServer(PtyPort(), IdnHandler()) as main, PtyServer(PtyPort(), EchoHandler()) as side:
        main.add_companion(side)
        assert _round_trip(main, side.port.path, b"jam rotor\n") == b"jam rotor\n"
        assert _round_trip(main, main.port.path, b"*IDN?\n") == IDN_REPLY


class _Recording:
    """A hold that says whether it is entered while the companion's handler runs."""

    def __init__(self, handler: EchoHandler) -> None:
        self.held = False
        self.fed_held: list[bool] = []
        self._handler = handler

    @contextlib.contextmanager
    def hold(self) -> Iterator[None]:
        self.held = True
        try:
            yield
        finally:
            self.held = False

    def feed(self, data: bytes) -> bytes:
        self.fed_held.append(self.held)
        return self._handler.feed(data)


def test_companion_handler_runs_inside_its_hold() -> None:
    recording = _Recording(EchoHandler())
    with PtyServer(PtyPort(), IdnHandler()) as main, PtyServer(PtyPort(), recording) as side:
        main.add_companion(side, hold=recording.hold)
        assert _round_trip(main, side.port.path, b"jam rotor\n") == b"jam rotor\n"
        assert recording.fed_held and all(recording.fed_held)
        assert not recording.held


def test_send_queues_unsolicited_bytes_larger_than_the_pty_buffer() -> None:
    payload = bytes(range(256)) * 1024  # 256 KiB: more than the pty holds at once
    with (
        PtyServer(PtyPort(), IdnHandler()) as main,
        PtyServer(PtyPort(), EchoHandler(), output_limit=len(payload) + 1) as side,
    ):
        main.add_companion(side)
        with serial.Serial(side.port.path, timeout=0) as host:
            side.send(payload)
            received = bytearray()

            def all_there() -> bool:
                received.extend(host.read(65536))
                return len(received) >= len(payload)

            _poll_until(main, all_there, rounds=20_000)
            assert bytes(received) == payload


def test_companion_rules() -> None:
    with PtyServer(PtyPort(), IdnHandler()) as main, PtyServer(PtyPort(), EchoHandler()) as side:
        main.add_companion(side)
        with pytest.raises(ValueError):
            main.add_companion(side)
        with pytest.raises(ValueError):
            main.add_companion(main)
    with pytest.raises(TransportError):
        side.send(b"x")


def test_serve_pty_announces_companion_paths_after_the_main_port() -> None:
    from usmdrive.transport import session

    announced = io.StringIO()
    side = PtyServer(PtyPort(), EchoHandler())
    quiet = PtyServer(PtyPort(), EchoHandler())
    ticks = 0

    def tick() -> float:
        nonlocal ticks
        ticks += 1
        if ticks == 3:
            raise KeyboardInterrupt  # ends run() the way a signal handler's stop would not
        return 0.0

    with side, quiet, pytest.raises(KeyboardInterrupt):
        session.serve_pty(
            IdnHandler(), tick=tick, announce=announced, companions=[(side, True), (quiet, False)]
        )
    lines = announced.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[1] == side.port.path
