"""Whole sessions: determinism, reconnects, the published soft start, VISA."""

from __future__ import annotations

import os
import time

import pytest
import serial

from tests.system.conftest import Served

SCRIPT = [
    "*RST", "LOAD:TORQ 0.1", "OUTP:RAMP 0.05", "OUTP ON", "SYST:STEP 0.1", "MEAS:SPE?",
    "MEAS:CURR? STAT", "MEAS:PHAS? STAT", "FREQ 47800", "SYST:STEP 0.05", "MEAS:SPE?",
    "MODE DUAL", "SYST:STEP 0.2", "MEAS:SPE?", "MEAS:CURR?", "MEAS:POW?", "SYST:TIME?",
]


def _replay(served: Served) -> list[str]:
    replies = []
    for line in SCRIPT:
        if line.endswith("?"):
            replies.append(served.query(line))
        else:
            served.write(line)
    return replies


def test_virtual_steps_are_deterministic(tmp_path) -> None:
    runs = []
    for _ in range(2):
        s = Served(["--clock", "virtual"], tmp_path)
        try:
            runs.append(_replay(s))
        finally:
            s.close()
    assert runs[0] == runs[1]
    assert float(runs[0][0]) > 0


def _settled_fds(served: Served, expected: int | None = None, window_s: float = 2.0) -> int:
    """The server's descriptor count once a host's close has been handled: the least
    seen within ``window_s`` (returned early once it is ``expected``). The server sees a
    hang-up a moment after it happens; under load a CI run counted 10 against 9."""
    least = served.fds()
    deadline = time.monotonic() + window_s
    while least != expected and time.monotonic() < deadline:
        time.sleep(0.05)
        least = min(least, served.fds())
    return least


def test_reopening_the_port_keeps_state_and_descriptors(served) -> None:
    served.write("FREQ 48200;PHAS 12")
    served.serial.close()
    baseline = _settled_fds(served, window_s=0.25)
    for _ in range(100):
        with serial.Serial(served.port, 115200, timeout=5) as port:
            port.write(b"PHAS?\n")
            assert port.readline() == b"12.0\n"
    assert _settled_fds(served, baseline) == baseline  # a leak of one per session: 109
    served.serial.open()
    assert served.query("PHAS?") == "12.0"


def test_soft_start_in_stat_mode_reaches_the_published_speed(served) -> None:
    served.write("*RST;LOAD:TORQ 0.2;:OUTP ON")
    served.write("SYST:STEP 1")
    speeds = []
    for _ in range(5):
        served.write("SYST:STEP 0.1")
        speeds.append(float(served.query("MEAS:SPE?")))
    mean = sum(speeds) / len(speeds)
    assert mean == pytest.approx(26.5, rel=0.05)


def test_sigterm_stops_cleanly_and_removes_the_link(tmp_path) -> None:
    link = tmp_path / "usm"
    s = Served(["--clock", "virtual", "--link", str(link), "--log", str(tmp_path / "t.csv")],
               tmp_path)
    assert os.readlink(link) == s.port
    s.write("OUTP ON")
    assert s.query("*OPC?") == "1"
    rc, err = s.close()
    assert rc == 0, err
    assert not os.path.lexists(link)
    log = (tmp_path / "t.csv").read_text().splitlines()
    assert log[0].startswith("wall_s,sim_s,event")
    assert any(",cmd,OUTP ON" in row for row in log)
    assert any(",cmd,*OPC?" in row for row in log)


def test_link_refuses_an_existing_path(tmp_path) -> None:
    taken = tmp_path / "taken"
    taken.write_text("mine")
    with pytest.raises(RuntimeError, match="exists"):
        Served(["--clock", "virtual", "--link", str(taken)], tmp_path)
    assert taken.read_text() == "mine"


def test_port_is_owner_only(served) -> None:
    assert os.stat(served.port).st_mode & 0o777 == 0o600


def test_visa_client_opens_the_port_and_the_link(tmp_path) -> None:
    pyvisa = pytest.importorskip("pyvisa")
    link = tmp_path / "usm-link"
    s = Served(["--clock", "virtual", "--link", str(link)], tmp_path)
    try:
        s.serial.close()
        rm = pyvisa.ResourceManager("@py")
        for resource in (f"ASRL{s.port}::INSTR", f"ASRL{link}::INSTR"):
            inst = rm.open_resource(resource, read_termination="\n", write_termination="\n",
                                    timeout=5000)
            try:
                assert inst.query("*IDN?").count(",") == 3
                inst.write("VOLT 220")
                assert float(inst.query("VOLT?")) == 220.0
            finally:
                inst.close()
        rm.close()
    finally:
        s.close()


def test_real_clock_refuses_step(tmp_path) -> None:
    s = Served(["--clock", "real"], tmp_path)
    try:
        s.write("SYST:STEP 0.1")
        assert s.error().startswith("-221,")
        t0 = float(s.query("SYST:TIME?"))
        time.sleep(0.3)
        assert float(s.query("SYST:TIME?")) > t0
    finally:
        s.close()
