"""End to end: ``usmdrive serve --clock virtual --can slcan`` in a subprocess, python-can
clients in other processes on the SLCAN pty, time moved over the host port."""

from __future__ import annotations

import json
import queue
import re
import signal
import subprocess
import sys
import textwrap
import threading
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path

import can
import pytest
import serial

from tests.stderr_file import StderrFile
from usmdrive.bench.can import dbc_path

#: wall-clock bound on any one exchange with a subprocess, s (never reached when it works)
WAIT_S = 60.0

CLIENT = textwrap.dedent('''
    """A CAN tool user's script: python-can on the SLCAN adapter, cantools with the DBC."""
    import json
    import sys

    import can
    import cantools

    channel, dbc = sys.argv[1], sys.argv[2]
    db = cantools.database.load_file(dbc)
    bus = can.Bus(interface="slcan", channel=channel, bitrate=500000, sleep_after_open=0)
    print("ready", flush=True)
    try:
        for line in sys.stdin:
            word, *rest = line.split()
            if word == "collect":
                wanted, counts, last = int(rest[0]), {}, {}
                while sum(counts.values()) < wanted:
                    frame = bus.recv(30.0)
                    if frame is None:
                        break
                    message = db.get_message_by_frame_id(frame.arbitration_id)
                    counts[message.name] = counts.get(message.name, 0) + 1
                    last[message.name] = message.decode(frame.data, decode_choices=False)
                print(json.dumps({"counts": counts, "last": last}), flush=True)
            elif word == "brake":
                message = db.get_message_by_name("BENCH_BRAKE_CMD")
                data = message.encode({"BrakeSetpoint": float(rest[0])}, strict=False)
                bus.send(can.Message(arbitration_id=message.frame_id, is_extended_id=False,
                                     data=data))
                print("sent", flush=True)
            elif word == "raw":
                bus.send(can.Message(arbitration_id=int(rest[0], 16), is_extended_id=False,
                                     data=bytes.fromhex(rest[1])))
                print("sent", flush=True)
            elif word == "quit":
                break
    finally:
        bus.shutdown()
''')


class _Lines:
    """A subprocess's stdout read line by line on a thread, with a timeout per line."""

    def __init__(self, stream) -> None:
        self._queue: queue.Queue[str] = queue.Queue()
        self._thread = threading.Thread(target=self._pump, args=(stream,), daemon=True)
        self._thread.start()

    def _pump(self, stream) -> None:
        for line in stream:
            self._queue.put(line.rstrip("\n"))
        self._queue.put("")  # end of stream

    def next(self) -> str:
        try:
            return self._queue.get(timeout=WAIT_S)
        except queue.Empty:
            raise AssertionError(f"no line within {WAIT_S} s") from None


class _Emulator:
    """``usmdrive serve --clock virtual --can slcan``, with pyserial on its host port."""

    def __init__(self, cwd: Path) -> None:
        self.stderr = StderrFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", "--can", "slcan"],
            stdout=subprocess.PIPE, stderr=self.stderr.handle, text=True, cwd=cwd)
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        self.slcan = self.proc.stdout.readline().strip()
        if not (self.port and self.slcan):
            self.proc.communicate(timeout=WAIT_S)
            raise RuntimeError(f"serve --can slcan did not start: {self.stderr.text()}")
        self.host = serial.Serial(self.port, 115200, timeout=WAIT_S)

    def query(self, line: str) -> str:
        self.host.write(line.encode() + b"\n")
        reply = self.host.readline()
        assert reply.endswith(b"\n"), f"no reply to {line!r}"
        return reply.decode().strip()

    def stop(self) -> tuple[int, str]:
        self.host.close()
        self.proc.send_signal(signal.SIGTERM)
        try:
            self.proc.communicate(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.communicate()
        err = self.stderr.text()
        self.stderr.close()
        return self.proc.returncode, err


@pytest.fixture
def emulator(tmp_path: Path) -> Iterator[_Emulator]:
    emu = _Emulator(tmp_path)
    try:
        yield emu
    finally:
        if emu.proc.poll() is None:
            emu.stop()


def test_slcan_path_is_alone_on_the_second_line(emulator: _Emulator) -> None:
    assert re.fullmatch(r"/dev/pts/\d+", emulator.port)
    assert re.fullmatch(r"/dev/pts/\d+", emulator.slcan)
    assert emulator.port != emulator.slcan
    assert emulator.query("*IDN?").startswith("usmdrive,")
    code, err = emulator.stop()
    assert code == 0, err
    assert "Traceback" not in err


def test_python_can_client_in_another_process_reads_and_brakes_the_bench(
        emulator: _Emulator, tmp_path: Path) -> None:
    script = tmp_path / "can_client.py"
    script.write_text(CLIENT, encoding="utf-8")
    client = subprocess.Popen([sys.executable, str(script), emulator.slcan, str(dbc_path())],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    assert client.stdin is not None and client.stdout is not None
    lines = _Lines(client.stdout)

    def ask(command: str) -> str:
        client.stdin.write(command + "\n")
        client.stdin.flush()
        return lines.next()

    try:
        assert lines.next() == "ready"
        # The client's open reached the adapter before this round trip through the
        # same loop returns, so no frame of the step below is lost to a closed channel.
        assert emulator.query("*OPC?") == "1"
        assert emulator.query("OUTP ON;:SYST:STEP 1;*OPC?") == "1"
        free = json.loads(ask("collect 220"))
        assert free["counts"] == {"BENCH_SPEED": 100, "BENCH_TORQUE": 100, "BENCH_TEMPS": 10,
                                  "BENCH_STATUS": 10}
        free_rpm = free["last"]["BENCH_SPEED"]["Speed"]
        assert free_rpm == pytest.approx(float(emulator.query("MEAS:SPE?")), abs=0.01)
        assert free_rpm > 25.0
        assert free["last"]["BENCH_STATUS"]["OutputOn"] == 1

        assert ask("brake 0.3") == "sent"
        # The frame crosses the SLCAN pty, the query the host's: the server may read the
        # host's first. Time stands still meanwhile (virtual clock), so asking again is
        # harmless; the brake must arrive within WAIT_S.
        deadline = time.monotonic() + WAIT_S
        while float(emulator.query("LOAD:TORQ?")) != pytest.approx(0.3):
            assert time.monotonic() < deadline, "the brake set point never arrived"
            time.sleep(0.01)
        assert emulator.query("SYST:STEP 1;*OPC?") == "1"
        braked = json.loads(ask("collect 220"))
        braked_rpm = braked["last"]["BENCH_SPEED"]["Speed"]
        assert braked_rpm < free_rpm - 5.0
        assert braked["last"]["BENCH_TORQUE"]["Brake"] == pytest.approx(0.3, abs=1e-4)
        assert braked["last"]["BENCH_TORQUE"]["Torque"] == pytest.approx(0.3, abs=1e-3)
        assert braked["last"]["BENCH_STATUS"]["BrakeAccepted"] == 1

        # out of range, then one data byte short: ignored and counted
        assert ask("brake 5.0") == "sent"
        assert ask("raw 100 2C") == "sent"
        assert float(emulator.query("LOAD:TORQ?")) == pytest.approx(0.3)
        assert emulator.query("SYST:STEP 0.1;*OPC?") == "1"
        after = json.loads(ask("collect 22"))
        status = after["last"]["BENCH_STATUS"]
        assert (status["BrakeAccepted"], status["BrakeRejected"], status["FramesMalformed"],
                status["LastBrakeRejected"]) == (1, 1, 1, 1)
        assert after["last"]["BENCH_SPEED"]["Speed"] < free_rpm - 5.0
        client.stdin.write("quit\n")
        client.stdin.flush()
        assert client.wait(timeout=WAIT_S) == 0, client.stderr.read()
    finally:
        if client.poll() is None:
            client.kill()
            client.wait()
    code, err = emulator.stop()
    assert code == 0, err
    assert "Traceback" not in err


def test_can_logger_in_another_process_shows_the_bench_traffic(
        emulator: _Emulator, tmp_path: Path) -> None:
    logger = subprocess.Popen(
        [sys.executable, "-u", "-m", "can.logger", "-i", "slcan", "-c", emulator.slcan,
         "--bus-kwargs", "sleep_after_open=0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
    assert logger.stdout is not None
    lines = _Lines(logger.stdout)
    try:
        assert lines.next().startswith("Connected to slcanBus")
        assert lines.next().startswith("Can Logger")
        assert emulator.query("*OPC?") == "1"  # the logger's open is through
        assert emulator.query("OUTP ON;:SYST:STEP 0.2;*OPC?") == "1"
        traffic = [lines.next() for _ in range(20 + 20 + 2 + 2)]
    finally:
        logger.send_signal(signal.SIGINT)
        try:
            logger.wait(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            logger.kill()
            logger.wait()
    ids = Counter(re.search(r"ID:\s+([0-9a-f]+)\s", line).group(1) for line in traffic)
    assert ids == {"200": 20, "210": 20, "220": 2, "230": 2}
    status = [line for line in traffic if re.search(r"ID:\s+230\s", line)]
    assert all("DL:  8" in line for line in status)
    code, err = emulator.stop()
    assert code == 0, err


def test_a_bad_can_spec_is_a_one_line_usage_error(tmp_path: Path) -> None:
    result = subprocess.run(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", "--can", "bogus"],
        capture_output=True, text=True, cwd=tmp_path, timeout=WAIT_S)
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.strip().splitlines() == [
        "usmdrive: error: unknown CAN front end 'bogus'; one of virtual:CHANNEL, slcan or "
        "socketcan:IFACE"]


def test_real_clock_broadcasts_without_any_host_command(tmp_path: Path) -> None:
    stderr = StderrFile()
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "real", "--can", "slcan"],
        stdout=subprocess.PIPE, stderr=stderr.handle, text=True, cwd=tmp_path)
    try:
        assert proc.stdout is not None
        proc.stdout.readline()
        path = proc.stdout.readline().strip()
        bus = can.Bus(interface="slcan", channel=path, sleep_after_open=0)
        try:
            ids = Counter()
            while sum(ids.values()) < 25:
                frame = bus.recv(WAIT_S)
                assert frame is not None, "no frame from the real-clock engine"
                ids[frame.arbitration_id] += 1
        finally:
            bus.shutdown()
        # 25 frames in a row span a 100 ms instant, where all four messages are due
        assert set(ids) == {0x200, 0x210, 0x220, 0x230}
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.communicate(timeout=WAIT_S)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
    err = stderr.text()
    stderr.close()
    assert proc.returncode == 0, err
