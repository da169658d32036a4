"""The SLCAN adapter through the clients a CAN user has, session after session.

Against a live ``usmdrive serve --clock virtual --can slcan``: python-can's ``slcan``
interface in this process, ``python -m can.logger`` as a subprocess writing a log
file that cantools reads, and pyserial sending ``V`` by hand. Every session on the
same server must get the bench's frames, with the values the host port reports: the
adapter used to go deaf after its first client hung up (its output queue waited for
an LF that SLCAN never sends).
"""

from __future__ import annotations

import queue
import signal
import subprocess
import sys
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import can
import cantools
import cantools.logreader
import pytest
import serial

from tests.robustness.serve_process import ServeProcess, query
from usmdrive.bench.can import dbc_path

#: wall-clock bound on any one exchange, s (never reached when it works)
WAIT_S = 30.0
#: simulated time stepped per session, s: 10 speed and torque frames, 1 of the others
STEP_S = 0.1
FRAMES_PER_STEP = {"BENCH_SPEED": 10, "BENCH_TORQUE": 10, "BENCH_TEMPS": 1, "BENCH_STATUS": 1}
#: braking torque set on the host port, N·m (the bench's Brake signal reports it)
BRAKE_NM = 0.15
#: how long the logger is left to take the step's frames before it is stopped, s
LOGGER_SETTLE_S = 1.5


@pytest.fixture(scope="module")
def database() -> cantools.database.Database:
    return cantools.database.load_file(str(dbc_path()))


@pytest.fixture
def bench(tmp_path: Path) -> Iterator[tuple[ServeProcess, serial.Serial]]:
    """The server (its SLCAN path in ``companions[0]``) and pyserial on its host port."""
    served = ServeProcess(["--clock", "virtual", "--can", "slcan"], tmp_path)
    try:
        if not served.companions:  # the second line may sit in the pipe's read buffer
            assert served.proc.stdout is not None
            served.companions.append(served.proc.stdout.readline().decode("ascii").strip())
        assert served.companions[0].startswith("/dev/pts/"), served.stderr_text()
        with served.host(timeout=WAIT_S) as host:
            host.write(f"LOAD:TORQ {BRAKE_NM}\nOUTP ON\n".encode("ascii"))
            assert query(host, "*OPC?") == "1"
            yield served, host
    finally:
        code = served.stop()
        assert code == 0, served.stderr_text()


def _step(host: serial.Serial) -> float:
    """Move simulated time by one session's step; the speed the host reads after it."""
    host.write(f"SYST:STEP {STEP_S}\n".encode("ascii"))
    assert query(host, "*OPC?") == "1"
    return float(query(host, "MEAS:SPE?"))


def _check_session(
    decoded: list[tuple[str, dict]], speed_rpm: float, alive_before: int | None
) -> int:
    """The frames of one session against the host port; returns the alive counter."""
    counts = Counter(name for name, _ in decoded)
    assert counts == FRAMES_PER_STEP
    last = {name: signals for name, signals in decoded}
    assert last["BENCH_SPEED"]["Speed"] == pytest.approx(speed_rpm, abs=0.01)
    assert last["BENCH_TORQUE"]["Brake"] == pytest.approx(BRAKE_NM, abs=1e-4)
    status = last["BENCH_STATUS"]
    assert (status["OutputOn"], status["SupplyOn"], status["Tripped"]) == (1, 1, 0)
    alive = int(status["AliveCounter"])
    if alive_before is not None:
        assert alive == (alive_before + 1) % 256  # one status frame per session step
    return alive


def _python_can_session(
    served: ServeProcess, host: serial.Serial, database: cantools.database.Database
) -> tuple[list, float]:
    bus = can.Bus(
        interface="slcan", channel=served.companions[0], bitrate=500000, sleep_after_open=0
    )
    try:
        # The open went through the same loop before this round trip returns.
        assert query(host, "*OPC?") == "1"
        speed = _step(host)
        decoded = []
        while len(decoded) < sum(FRAMES_PER_STEP.values()):
            frame = bus.recv(WAIT_S)
            assert frame is not None, f"no frame after {len(decoded)}"
            message = database.get_message_by_frame_id(frame.arbitration_id)
            decoded.append((message.name, message.decode(frame.data, decode_choices=False)))
        assert bus.recv(0.2) is None  # nothing more than the step's frames
    finally:
        bus.shutdown()
    return decoded, speed


def _lines(stream) -> queue.Queue[str]:
    lines: queue.Queue[str] = queue.Queue()

    def pump() -> None:
        for line in stream:
            lines.put(line.rstrip("\n"))
        lines.put("")

    threading.Thread(target=pump, daemon=True).start()
    return lines


def _logger_session(
    served: ServeProcess, host: serial.Serial, log: Path, database: cantools.database.Database
) -> tuple[list, float]:
    logger = subprocess.Popen(
        [
            sys.executable,
            "-u",
            "-m",
            "can.logger",
            "-i",
            "slcan",
            "-c",
            served.companions[0],
            "--bus-kwargs",
            "sleep_after_open=0",
            "-f",
            str(log),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        cwd=log.parent,
    )
    assert logger.stdout is not None
    lines = _lines(logger.stdout)
    try:
        first = lines.get(timeout=WAIT_S)
        assert first.startswith("Connected to"), first
        assert lines.get(timeout=WAIT_S).startswith("Can Logger")
        assert query(host, "*OPC?") == "1"  # the logger's open is through
        speed = _step(host)
        time.sleep(LOGGER_SETTLE_S)
    finally:
        logger.send_signal(signal.SIGINT)  # the logger closes its file on Ctrl-C
        try:
            logger.wait(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            logger.kill()
            logger.wait()
    decoded = []
    with log.open(encoding="ascii") as text:
        for entry in cantools.logreader.Parser(text):
            message = database.get_message_by_frame_id(entry.frame_id)
            decoded.append((message.name, message.decode(entry.data, decode_choices=False)))
    return decoded, speed


def _version_by_hand(path: str) -> None:
    """Open, ``V``, close, as a terminal user or a port probe would; twice."""
    for _ in range(2):
        with serial.Serial(path, 115200, timeout=5.0) as adapter:
            adapter.write(b"V\r")
            assert adapter.read(6) == b"V1001\r"


def test_every_client_session_gets_the_bench_frames(
    bench: tuple[ServeProcess, serial.Serial], database: cantools.database.Database, tmp_path: Path
) -> None:
    served, host = bench
    _version_by_hand(served.companions[0])
    alive = None
    for round_ in range(2):  # the same clients again on the same server
        decoded, speed = _python_can_session(served, host, database)
        alive = _check_session(decoded, speed, alive)
        decoded, speed = _logger_session(served, host, tmp_path / f"bench{round_}.log", database)
        alive = _check_session(decoded, speed, alive)
    assert speed > 0.0  # the motor is turning: the values are live readings
    _version_by_hand(served.companions[0])


def test_version_reply_after_reopening_the_adapter(
    bench: tuple[ServeProcess, serial.Serial],
) -> None:
    served, _ = bench
    path = served.companions[0]
    for attempt in range(3):  # open/close/open: every open gets its reply
        with serial.Serial(path, 115200, timeout=5.0) as adapter:
            adapter.write(b"V\r")
            assert adapter.read(6) == b"V1001\r", f"open {attempt + 1}"


def test_a_command_cut_off_by_a_hang_up_is_not_joined_to_the_next(
    bench: tuple[ServeProcess, serial.Serial],
) -> None:
    served, _ = bench
    path = served.companions[0]
    with serial.Serial(path, 115200, timeout=5.0) as adapter:
        adapter.write(b"t10")  # half a frame, then the client is gone
        adapter.flush()
        time.sleep(0.3)  # read by the server before the close
    time.sleep(0.3)
    with serial.Serial(path, 115200, timeout=5.0) as adapter:
        adapter.write(b"V\r")
        assert adapter.read(6) == b"V1001\r"  # not BEL for "t10V"
