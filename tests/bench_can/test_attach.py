"""attach_can: the ``--can`` front ends in one process (virtual, slcan, socketcan)."""

from __future__ import annotations

import os
from collections import Counter

import can
import pytest
import serial

from usmdrive.bench.can import BRAKE_CMD, CanSpecError, attach_can, decode, encode
from usmdrive.bench.can import attach as attach_module
from usmdrive.errors import UsageError
from usmdrive.protocol import Interpreter
from usmdrive.transport import PtyPort, PtyServer

from .conftest import drain, output_on


@pytest.mark.parametrize("spec, message", [
    ("bogus", "unknown CAN front end"),
    ("udp_multicast:239.0.0.1", "unknown CAN front end"),
    ("virtual", "needs a channel"),
    ("socketcan:", "needs a channel"),
    ("slcan:/dev/ttyUSB0", "takes no channel"),
    ("socketcan:nosuchcan7", "no network interface"),
])
def test_bad_specs_are_usage_errors(engine, spec: str, message: str) -> None:
    with pytest.raises(CanSpecError, match=message) as info:
        attach_can(spec, engine)
    assert isinstance(info.value, UsageError)
    assert engine.observers == []


def test_virtual_front_end_keeps_simulated_time_stamps(engine, channel, database) -> None:
    bench, companion = attach_can(f"virtual:{channel}", engine)
    host = can.Bus(interface="virtual", channel=channel)
    try:
        assert companion is None
        engine.step(0.1)
        frames = drain(host)
        assert Counter(decode(database, f)[0] for f in frames)["BENCH_SPEED"] == 10
        assert max(f.timestamp for f in frames) == pytest.approx(0.1)
    finally:
        bench.close()
        host.shutdown()


@pytest.mark.skipif(not os.path.exists("/sys/class/net/vcan0"),
                    reason="no vcan0 interface here (ip link add dev vcan0 type vcan needs "
                           "root and the vcan module); virtual and slcan are the tested paths")
def test_socketcan_front_end_on_vcan0(engine, database) -> None:  # pragma: no cover - needs vcan
    bench, companion = attach_can("socketcan:vcan0", engine)
    host = can.Bus(interface="socketcan", channel="vcan0")
    try:
        assert companion is None
        engine.step(0.05)
        names = Counter(decode(database, f)[0] for f in iter(lambda: host.recv(0.5), None))
        assert names["BENCH_SPEED"] == 5
        host.send(encode(database, BRAKE_CMD, {"BrakeSetpoint": 0.5}))
        for _ in range(100):
            engine.step(0.001)
            if engine.firmware.settings.load_torque_nm == 0.5:
                break
        assert engine.firmware.settings.load_torque_nm == pytest.approx(0.5)
    finally:
        bench.close()
        host.shutdown()


def _poll(main: PtyServer, done, rounds: int = 400) -> None:
    for _ in range(rounds):
        if done():
            return
        main.poll(0.02)
    raise AssertionError("condition not reached")


def _read_frames(main: PtyServer, link: serial.Serial, count: int) -> list[str]:
    """Serve the loop until ``count`` CR-terminated replies or frames have arrived."""
    received = bytearray()

    def enough() -> bool:
        received.extend(link.read(65536))
        return received.count(b"\r") >= count

    _poll(main, enough)
    return received.decode().split("\r")[:-1]


def test_slcan_companion_served_from_the_main_loop_single_threaded(engine, database) -> None:
    bench, companion = attach_can("slcan", engine)
    assert companion is not None
    interpreter = Interpreter(engine.firmware)
    main = PtyServer(PtyPort(), interpreter)
    try:
        main.add_companion(companion)
        with serial.Serial(companion.port.path, timeout=0) as link:
            link.write(b"S6\rO\r")
            assert _read_frames(main, link, 2) == ["", ""]
            output_on(engine)
            engine.step(0.05)  # in the loop's thread, as SYST:STEP would run
            lines = _read_frames(main, link, 5 + 5 + 0)
            speeds = [line for line in lines if line.startswith("t200")]
            assert len(speeds) == 5
            # A brake frame acts at once, before time moves on.
            frame = encode(database, BRAKE_CMD, {"BrakeSetpoint": 0.25})
            link.write(f"t100{len(frame.data)}{bytes(frame.data).hex().upper()}\r".encode())
            _poll(main, lambda: engine.firmware.settings.load_torque_nm == 0.25)
            assert engine.bench.brake_nm == pytest.approx(0.25)
            assert bench.counters.brake_accepted == 1
            link.write(b"C\r")
            _poll(main, lambda: not bench.bus.adapter.is_open)
            link.read(65536)  # the acknowledgements
            engine.step(0.05)
            main.poll(0.05)
            assert b"t200" not in link.read(65536)  # closed: no bus traffic to the host
    finally:
        bench.close()
        companion.close()
        main.close()


def test_a_host_that_does_not_read_costs_bounded_output_and_shows_overrun(
        engine, monkeypatch) -> None:
    monkeypatch.setattr(attach_module, "SLCAN_BACKLOG_LIMIT", 4096)
    bench, companion = attach_can("slcan", engine)
    assert companion is not None
    try:
        companion.poll(0.0)
        with serial.Serial(companion.port.path, timeout=0) as link:
            link.write(b"O\r")
            _poll(companion, lambda: bench.bus.adapter.is_open)
            engine.step(20.0)  # about 64 kB of frames that nobody reads
            assert companion.pending_output <= 4096
            assert bench.bus.dropped > 1000
            assert companion.stats.dropped_lines == 0  # the server's queue never overflowed
            link.reset_input_buffer()
            link.write(b"F\r")
            received = bytearray()

            def flags_read() -> bool:
                received.extend(link.read(65536))
                return b"\rF" in received

            _poll(companion, flags_read)
            assert b"\rF08\r" in received
    finally:
        bench.close()
        companion.close()
