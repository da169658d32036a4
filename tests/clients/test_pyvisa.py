"""pyvisa with the pure-Python backend (``@py``) against a live ``usmdrive serve`` pty.

What a bench engineer's VISA script does: ``ASRL<pty>::INSTR``, ``query``,
``query_ascii_values``; one ``query`` reads one response message (IEEE 488.2 8.4), so a
chained query must not leave a reply behind for the next one. Values are compared with
what ``DriveClient`` reads at the same virtual time, and with the status registers'
documented meanings.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

pyvisa = pytest.importorskip("pyvisa")

from usmdrive.host import DriveClient  # noqa: E402

#: the motor runs this long before it is read, simulated s (past the 0.1 s soft start)
RUN_S = 0.5
OPEN_CLOSE_CYCLES = 200


class Served:
    """A live virtual-clock emulator with its host and control ports."""

    def __init__(self, tmp_path: Path) -> None:
        self.control_path = tmp_path / "control"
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
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            text=True,
        )
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        assert self.port, "usmdrive serve printed no port"

    def inject(self, line: str) -> None:
        """Send one line to the fault-injection port and wait until it ran."""
        with serial.Serial(str(self.control_path), timeout=10) as control:
            control.write(f"{line};*OPC?\n".encode("ascii"))
            assert control.readline() == b"1\n"

    def stop(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=20)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    running = Served(tmp_path_factory.mktemp("pyvisa"))
    try:
        yield running
    finally:
        running.stop()


@pytest.fixture
def served(server: Served) -> Served:
    """The module's emulator with no fault, at *RST, empty queue, status preset."""
    server.inject("FAULT:CLE ALL")
    with serial.Serial(server.port, timeout=60) as link:
        link.write(b"*RST;*CLS;STAT:PRES;*OPC?\n")
        assert link.readline() == b"1\n"
    return server


@pytest.fixture
def rm() -> Iterator[object]:
    manager = pyvisa.ResourceManager("@py")
    try:
        yield manager
    finally:
        manager.close()


def _open(rm, port: str):
    return rm.open_resource(
        f"ASRL{port}::INSTR", read_termination="\n", write_termination="\n", timeout=10_000
    )


def _running(rm, port: str):
    inst = _open(rm, port)
    inst.write(f"*RST;OUTP ON;:SYST:STEP {RUN_S}")
    return inst


def test_single_and_chained_queries_each_read_one_message(served: Served, rm) -> None:
    inst = _running(rm, served.port)
    try:
        manufacturer, model, _, version = inst.query("*IDN?").split(",")
        assert (manufacturer, model) == ("usmdrive", "USM-DV emulator")
        speed_text, current_text = inst.query("MEAS:SPE?;:MEAS:CURR?").split(";")
        # the next query reads its own message, not the current left behind
        assert inst.query("*IDN?").split(",")[3] == version
        assert float(inst.query("SYST:TIME?")) == RUN_S
        values = inst.query_ascii_values("MEAS:SPE?;TORQ?;POW?", separator=";")
        assert inst.query("SYST:ECHO? 31337") == "31337"
        # a query that errors contributes no unit; the rest still arrive in order
        partial = inst.query("MEAS:SPE?;FOO?;:SYST:TIME?").split(";")
        assert inst.query("SYST:ERR?") == '-113,"Undefined header"'
    finally:
        inst.close()
    assert len(values) == 3 and len(partial) == 2
    with DriveClient(served.port) as drive:  # same virtual time: the same readings
        speed = drive.measure_speed()
        assert float(speed_text) == speed > 1.0
        assert float(current_text) == drive.measure_current() > 0.0
        assert values == [speed, drive.measure_torque(), drive.measure_power()]
        assert float(partial[0]) == speed and float(partial[1]) == RUN_S
    # mechanical power is torque times angular speed
    assert values[2] == pytest.approx(values[1] * values[0] * 2 * math.pi / 60, rel=1e-9)


def test_status_registers_and_self_test_through_pyvisa(served: Served, rm) -> None:
    inst = _open(rm, served.port)
    try:
        assert inst.query("SYST:CLOC?;*TST?") == "VIRT;0"
        inst.write("*CLS;STAT:PRES;:STAT:OPER:ENAB 512;:STAT:QUES:ENAB 8")
        assert int(inst.query("*STB?")) & 0x88 == 0
        inst.write(f"OUTP ON;:SYST:STEP {RUN_S}")
        # ready for tracking: the condition holds, the rising edge is latched, summarised
        # into STB bit 7 (OPER); reading the event clears it and the summary
        assert inst.query_ascii_values(
            "*STB?;STAT:OPER:COND?;EVEN?;*STB?", separator=";", converter="d"
        ) == [128, 512, 512 | 256 | 2, 16]
        assert inst.query("STAT:OPER?;*STB?") == "0;16"  # MAV only: nothing new latched
        assert int(inst.query("STAT:OPER:COND?")) == 512
        # bus sag behind the closed switch: 106, the questionable POWer bit (3) summarised
        # into STB bit 3, the self-test's bus check fails, tracking is no longer ready
        served.inject("FAULT:INJ SUPP:SAG,5")
        inst.write("SYST:STEP 0.05")
        assert inst.query_ascii_values(
            "STAT:QUES:COND?;EVEN?;:STAT:OPER:COND?", separator=";", converter="d"
        ) == [8, 8, 0]
        assert int(inst.query("*STB?")) & 0x08 == 0  # event read: summary gone
        assert inst.query("*TST?") == "4"
        # a current sensor that stops answering: the sensor-fault bit and *TST? bit 0
        served.inject("FAULT:CLE ALL;:FAULT:INJ SENS:NACK,STAT")
        inst.write("SYST:STEP 0.05")
        assert int(inst.query("STAT:QUES:COND?")) == 512
        assert inst.query("*TST?") == "1"
        served.inject("FAULT:CLE ALL")
        inst.write("SYST:STEP 0.1")
        assert inst.query("STAT:QUES:COND?;*TST?") == "0;0"
        # *CLS clears the latched events, STAT:PRES the enables
        inst.write("*CLS")
        assert inst.query("STAT:QUES?;:STAT:PRES;:STAT:OPER:ENAB?;:STAT:QUES:ENAB?") == "0;0;0"
    finally:
        inst.close()


def test_open_close_200_times_every_reply_matches(served: Served, rm) -> None:
    start = time.monotonic()
    for cycle in range(OPEN_CLOSE_CYCLES):
        inst = _open(rm, served.port)
        try:
            assert inst.query(f"SYST:ECHO? {cycle};*OPC?") == f"{cycle};1"
        finally:
            inst.close()
    elapsed = time.monotonic() - start
    assert elapsed < 60.0, f"{OPEN_CLOSE_CYCLES} open/query/close cycles took {elapsed:.1f} s"
    inst = _open(rm, served.port)
    try:
        assert inst.query("*IDN?").startswith("usmdrive,")
        assert inst.query("SYST:ERR?") == '0,"No error"'
    finally:
        inst.close()
