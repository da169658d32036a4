"""``usmdrive serve --clock virtual --control PATH`` end to end: two real ptys, pyserial on both."""

from __future__ import annotations

import os
import stat
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from usmdrive.testing.plugin import stop_process


class Bench:
    """A served emulator with its host port and its control port open."""

    def __init__(self, tmp_path: Path, *extra: str) -> None:
        self.control_path = tmp_path / "usm-control"
        # stderr to a file: a pipe nobody reads would fill and block the server
        self.stderr_path = tmp_path / "serve-stderr.txt"
        with self.stderr_path.open("w") as stderr:
            self.proc = subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "usmdrive",
                    "serve",
                    "--clock",
                    "virtual",
                    "--control",
                    str(self.control_path),
                    *extra,
                ],
                stdout=subprocess.PIPE,
                stderr=stderr,
                text=True,
                cwd=tmp_path,
            )
        assert self.proc.stdout is not None
        self.host_path = self.proc.stdout.readline().strip()
        if not self.host_path:
            self.proc.wait(30)
            raise RuntimeError(f"serve printed no port: {self.stderr()}")
        try:
            self.host = serial.Serial(self.host_path, 115200, timeout=10)
            self.control = serial.Serial(str(self.control_path), 115200, timeout=10)
        except BaseException:
            self.proc.kill()
            self.proc.communicate()
            raise

    @staticmethod
    def _query(port: serial.Serial, line: str) -> str:
        port.write(line.encode("ascii") + b"\n")
        reply = port.readline()
        assert reply.endswith(b"\n"), f"no reply to {line!r}: {reply!r}"
        return reply.decode("ascii").rstrip("\n")

    def host_q(self, line: str) -> str:
        return self._query(self.host, line)

    def ctl_q(self, line: str) -> str:
        return self._query(self.control, line)

    def host_w(self, line: str) -> None:
        """Write to the host port and wait until it has run (the ports are not ordered)."""
        assert self.host_q(f"{line};*OPC?") == "1"

    def ctl_w(self, line: str) -> None:
        """Write to the control port and wait until it has run."""
        assert self.ctl_q(f"{line};*OPC?") == "1"

    def host_errors(self) -> list[int]:
        text = self.host_q("SYST:ERR:ALL?")
        return [c for c in (int(x) for x in text.split(",")[::2]) if c != 0]

    def stderr(self) -> str:
        """What the server has written to stderr so far."""
        return self.stderr_path.read_text()

    def close(self) -> tuple[int, str]:
        for port in (self.host, self.control):
            if not port.closed:
                port.close()
        stop_process(self.proc, 20.0)
        return self.proc.returncode, self.stderr()


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Bench]:
    b = Bench(tmp_path_factory.mktemp("control"))
    yield b
    b.close()


@pytest.fixture
def bench(served: Bench) -> Bench:
    """The module's emulator with no fault, settings at *RST, both error queues empty."""
    served.ctl_w("FAULT:CLE ALL;*CLS")
    served.host_w("*RST;*CLS")
    return served


def test_control_port_is_owner_only_and_announced_nowhere(bench: Bench) -> None:
    mode = stat.S_IMODE(os.stat(bench.control_path).st_mode)
    assert mode == 0o600
    assert os.path.realpath(bench.control_path) != os.path.realpath(bench.host_path)
    assert bench.ctl_q("*IDN?").startswith("usmdrive,USM-DV fault injector,")
    assert bench.host_q("*IDN?").startswith("usmdrive,USM-DV emulator,")


def test_sensor_nack_seen_on_the_host_and_recovered(bench: Bench) -> None:
    bench.host_w("OUTP ON;:SYST:STEP 0.3")
    good = float(bench.host_q("MEAS:CURR? STAT"))
    assert good > 0.5
    bench.ctl_w("FAULT:INJ SENS:NACK,STAT")
    assert bench.ctl_q("FAULT:LIST?") == '"SENS:NACK,STAT"'
    bench.host_w("SYST:STEP 0.01")
    assert bench.host_q("SYST:ERR?") == '102,"Current sensor not answering"'
    bench.host_w("FREQ 47800;:SYST:STEP 0.1")
    assert float(bench.host_q("MEAS:CURR? STAT")) == good  # the last good reading
    bench.ctl_w("FAULT:CLE SENS:NACK")
    bench.host_w("SYST:STEP 0.05")
    assert float(bench.host_q("MEAS:CURR? STAT")) != good
    assert bench.host_errors() == []
    assert bench.ctl_q("FAULT:LIST?") == "NONE"


def test_bridge_short_trips_and_clears(bench: Bench) -> None:
    bench.host_w("OUTP ON;:SYST:STEP 0.3")
    bench.ctl_w("FAULT:INJ BRID:SHOR,A")
    t0 = float(bench.ctl_q("SYST:TIME?"))
    bench.host_w("SYST:STEP 0.002")
    assert bench.host_q("OUTP?") == "0"
    assert bench.host_errors() == [101]
    assert float(bench.host_q("SYST:TIME?")) - t0 == pytest.approx(0.002)
    bench.ctl_w("FAULT:CLE ALL")
    bench.host_w("OUTP ON;:SYST:STEP 0.3")
    assert bench.host_q("OUTP?") == "1"
    assert float(bench.host_q("MEAS:SPE?")) > 20.0
    assert bench.host_errors() == []


def test_undervoltage_and_recovery(bench: Bench) -> None:
    bench.host_w("OUTP ON;:SYST:STEP 0.3")
    bench.ctl_w("FAULT:INJ SUPP:SAG,8.5 V")
    bench.host_w("SYST:STEP 0.02")
    assert bench.host_errors() == [106]
    assert bench.host_q("OUTP?") == "0"
    bench.ctl_w("FAULT:CLE SUPP:SAG")
    bench.host_w("SYST:STEP 0.01;:OUTP ON;:SYST:STEP 0.3")
    assert float(bench.host_q("MEAS:VOLT? STAT")) == pytest.approx(300.0, rel=0.01)


def test_bad_control_commands_get_errors_there_and_change_nothing(bench: Bench) -> None:
    bench.ctl_w("FAULT:INJ ROT:JAM")
    for line in (
        "FAULT:INJ NOPE",
        "FAULT:INJ SUPP:SAG,500",
        "FAULT:BOGUS",
        "FAULT:INJ SENS:NACK",
        "OUTP ON",
    ):
        bench.control.write(line.encode() + b"\n")
    assert bench.ctl_q("SYST:ERR?") == '-224,"Illegal parameter value"'
    assert bench.ctl_q("SYST:ERR?") == '-222,"Data out of range"'
    assert bench.ctl_q("SYST:ERR?") == '-113,"Undefined header"'
    assert bench.ctl_q("SYST:ERR?") == '-109,"Missing parameter"'
    assert bench.ctl_q("SYST:ERR?") == '-113,"Undefined header"'
    assert bench.ctl_q("SYST:ERR?") == '0,"No error"'
    assert bench.ctl_q("FAULT:LIST?") == '"ROT:JAM"'
    assert bench.host_q("OUTP?") == "0"
    assert bench.host_errors() == []  # the host saw nothing of it
    bench.host_w("FAULT:COUN?")  # and the host has none of the control commands
    assert bench.host_errors() == [-113]


@pytest.mark.parametrize(
    "line",
    [
        "FAULT:INJ SUPP:SAG,1E+999999999",
        "FAULT:INJ RES:JUMP,1e999999999",
        "FAULT:INJ LINE:DROP,-1e999999999",
        "FAULT:INJ RES:JUMP,1e999999 KHZ",
    ],
)
def test_a_number_beyond_any_float_is_out_of_range_and_the_server_stays(
    bench: Bench, line: str
) -> None:
    # Each of these killed serve (decimal.Overflow out of the control port's own parser).
    bench.ctl_w("FAULT:INJ ROT:JAM")
    bench.control.write(line.encode() + b"\n")
    assert bench.ctl_q("SYST:ERR?") == '-222,"Data out of range"'
    assert bench.ctl_q("SYST:ERR?") == '0,"No error"'
    assert bench.ctl_q("FAULT:LIST?") == '"ROT:JAM"'
    assert bench.host_q("*IDN?").startswith("usmdrive,USM-DV emulator,")
    assert bench.host_errors() == []
    assert bench.proc.poll() is None
    assert "Traceback" not in bench.stderr()


def test_delayed_replies_arrive_after_simulated_time(bench: Bench) -> None:
    bench.ctl_w("FAULT:INJ LINE:DEL,50 MS")
    assert bench.ctl_q("FAULT:COUN?") == "1"
    bench.host.write(b"*IDN?\n")
    bench.host.timeout = 0.5
    assert bench.host.readline() == b""  # held: simulated time stands still
    bench.host.timeout = 10
    bench.host.write(b"SYST:STEP 0.06\n")
    assert bench.host.readline().startswith(b"usmdrive,USM-DV emulator")
    bench.ctl_w("FAULT:CLE LINE:DEL")
    assert bench.ctl_q("FAULT:LIST?") == "NONE"
    assert bench.host_q("*OPC?") == "1"


def test_dropped_bytes_on_the_host_line(bench: Bench) -> None:
    bench.ctl_w("FAULT:INJ LINE:DROP,1")
    assert bench.ctl_q("FAULT:COUN?") == "1"
    bench.host.write(b"*IDN?\n")
    bench.host.timeout = 0.5
    assert bench.host.readline() == b""
    bench.host.timeout = 10
    bench.ctl_w("FAULT:CLE ALL")
    assert bench.ctl_q("FAULT:COUN?") == "0"
    assert bench.host_q("*OPC?") == "1"


def test_an_existing_control_path_is_refused(tmp_path: Path) -> None:
    taken = tmp_path / "usm-control"
    taken.write_text("mine")
    proc = subprocess.run(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", "--control", str(taken)],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=tmp_path,
    )
    assert proc.returncode == 2
    assert "usm-control" in proc.stderr
    assert taken.read_text() == "mine"


def test_the_control_link_goes_away_on_exit(tmp_path: Path) -> None:
    b = Bench(tmp_path)
    assert b.control_path.is_symlink()
    code, _ = b.close()
    assert code == 0
    deadline = time.monotonic() + 5
    while b.control_path.is_symlink() and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not b.control_path.exists() and not b.control_path.is_symlink()


def test_real_clock_control_port(tmp_path: Path) -> None:
    b = Bench(tmp_path, "--clock", "real")
    try:
        b.host_w("OUTP ON")
        b.ctl_w("FAULT:INJ SENS:NACK,ROT")
        deadline = time.monotonic() + 10
        errors: list[int] = []
        while not errors and time.monotonic() < deadline:
            time.sleep(0.05)
            errors = b.host_errors()
        assert errors == [102]
        b.ctl_w("FAULT:INJ LINE:DEL,0.3")
        assert b.ctl_q("FAULT:LIST?") == '"SENS:NACK,ROT","LINE:DEL,0.3"'
        # the reply leaves from the serve loop's tick once 0.3 s of (real) time passed
        b.host.reset_input_buffer()
        sent = time.monotonic()
        b.host.write(b"*IDN?\n")
        reply = b.host.readline()
        waited = time.monotonic() - sent
        assert reply.startswith(b"usmdrive,")
        assert 0.25 <= waited < 3.0, f"reply after {waited:.3f} s"
        b.ctl_w("FAULT:CLE LINE:DEL")
    finally:
        code, _ = b.close()
    assert code == 0


def test_a_host_that_hangs_up_leaves_nothing_behind_with_the_control_port(tmp_path: Path) -> None:
    # The host's line runs through the fault wrapper: a hang-up must still drop the
    # half line (PROTOCOL.md section 1) and any reply a LINE:DEL fault holds.
    b = Bench(tmp_path)
    try:
        b.ctl_w("FAULT:INJ LINE:DEL,1")
        b.host.write(b"*IDN?\n")  # its reply is held for a second of simulated time
        b.host.write(b"*ID")  # and a half line
        b.host.flush()
        time.sleep(0.3)
        b.host.close()
        time.sleep(0.3)  # the server sees the close
        b.ctl_w("FAULT:CLE LINE:DEL")
        b.host = serial.Serial(b.host_path, 115200, timeout=10)
        time.sleep(0.05)
        b.host.write(b"N?\n")  # glued to the stale half this would be *IDN?
        b.host.write(b"SYST:ERR?\n")
        assert b.host.readline() == b'-113,"Undefined header"\n'
        assert b.host.in_waiting == 0 or not b.host.read(b.host.in_waiting).startswith(b"usm")
    finally:
        code, _ = b.close()
    assert code == 0
