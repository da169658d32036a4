"""Companion ports served from one loop: a second pty answered on the same thread."""

from __future__ import annotations

import io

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


def test_companion_port_is_answered_by_the_main_loop() -> None:
    with PtyServer(PtyPort(), IdnHandler()) as main, PtyServer(PtyPort(), EchoHandler()) as side:
        main.add_companion(side)
        with serial.Serial(side.port.path, timeout=0) as host:
            host.write(b"jam rotor\n")
            received = bytearray()

            def got_line() -> bool:
                received.extend(host.read(64))
                return received.endswith(b"\n")

            _poll_until(main, got_line)
            assert bytes(received) == b"jam rotor\n"
        with serial.Serial(main.port.path, timeout=0) as host:
            host.write(b"*IDN?\n")
            reply = bytearray()

            def got_idn() -> bool:
                reply.extend(host.read(128))
                return reply.endswith(b"\n")

            _poll_until(main, got_idn)
            assert bytes(reply) == IDN_REPLY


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
