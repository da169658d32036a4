"""``DriveClient`` and ``usmdrive host`` after a timeout, against a live ``usmdrive serve``.

A reply that comes too late must never be returned as the answer of a later query:
the client resynchronises with a numbered ``SYST:ECHO?`` marker (or raises) first.
"""

from __future__ import annotations

import io
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest
import serial

from tests.busy_load import write_busy_scenario
from usmdrive.commands import host_cmd
from usmdrive.host import DriveClient, DriveTimeout

#: simulated seconds of one slow line: with the busy load, several times the reply
#: timeout of wall time (a quiet engine runs it in milliseconds)
SLOW_STEP_S = 20
#: reply timeout that a SLOW_STEP_S step always overruns, s
SHORT_TIMEOUT_S = 0.05


@pytest.fixture(scope="module")
def served(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """The pty of a live virtual-clock emulator under a busy load, shared by the module's
    tests."""
    scenario = write_busy_scenario(tmp_path_factory.mktemp("busy") / "busy.toml",
                                   4 * SLOW_STEP_S)
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", "--scenario",
         str(scenario)],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        yield proc.stdout.readline().strip()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


@pytest.fixture
def port(served: str) -> str:
    """The shared emulator at *RST with an empty error queue (time back at 0)."""
    with serial.Serial(served, timeout=60) as link:
        link.write(b"*RST;*CLS;*OPC?\n")
        assert link.readline() == b"1\n"
    return served


def _first_answer(drive: DriveClient, command: str, limit_s: float = 120.0) -> str:
    """The first reply ``query`` returns, retrying while it raises DriveTimeout."""
    deadline = time.monotonic() + limit_s
    while True:
        try:
            return drive.query(command)
        except DriveTimeout:
            if time.monotonic() > deadline:
                raise


def test_after_a_timeout_the_next_query_gets_its_own_reply(port: str) -> None:
    with DriveClient(port, timeout=SHORT_TIMEOUT_S) as drive:
        with pytest.raises(DriveTimeout):
            drive.query(f"SYST:STEP {SLOW_STEP_S};:SYST:TIME?")
        assert not drive.in_step or drive.time() == SLOW_STEP_S
        # The late "20.0" is never the identity's answer.
        identity = _first_answer(drive, "*IDN?")
        assert identity.startswith("usmdrive,USM-DV emulator,"), identity
        assert drive.in_step
        # and the stream is in step: every later reply is its query's own
        assert drive.query("SYST:TIME?;*OPC?") == f"{float(SLOW_STEP_S)};1"
        assert drive.query("SYST:ECHO? 4711") == "4711"


@pytest.mark.parametrize("check", [True, False])
def test_a_late_step_and_query_reply_is_never_the_next_ones(port: str, check: bool) -> None:
    # the trackers' one-line iteration: its late message must not answer the next line
    with DriveClient(port, timeout=SHORT_TIMEOUT_S, check=check, resync_timeout=60.0) as drive:
        with pytest.raises(DriveTimeout):
            drive.step_and_query(SLOW_STEP_S, "SYST:TIME?", first="FREQ 50000")
        drive.serial.timeout = 60.0  # from here on every reply comes in time
        # SLOW_STEP_S alone would be the late message's time (20.0)
        assert drive.step_and_query(0.5, "SYST:TIME?;:FREQ?") == f"{SLOW_STEP_S + 0.5};50000.0"
        assert drive.in_step


def test_unchecked_queries_resynchronise_too(port: str) -> None:
    with DriveClient(port, timeout=SHORT_TIMEOUT_S, check=False) as drive:
        with pytest.raises(DriveTimeout):
            drive.query(f"SYST:STEP {SLOW_STEP_S};:SYST:TIME?")
        assert _first_answer(drive, "*OPC?") == "1"
        assert drive.query("SYST:TIME?") == f"{float(SLOW_STEP_S)}"


def test_a_reply_nobody_asked_for_is_never_returned(port: str) -> None:
    with DriveClient(port, timeout=5.0, check=False) as drive:
        drive.serial.write(b"*IDN?\n")  # behind the client's back: a stray reply arrives
        deadline = time.monotonic() + 10.0
        while drive.serial.in_waiting == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert drive.serial.in_waiting > 0
        assert drive.query("SYST:TIME?") == "0.0"


def test_resync_that_fails_raises_and_returns_nothing(port: str) -> None:
    with DriveClient(port, timeout=SHORT_TIMEOUT_S, resync_timeout=0.1) as drive:
        with pytest.raises(DriveTimeout):
            drive.query(f"SYST:STEP {SLOW_STEP_S};:SYST:TIME?")
        # the drive is still stepping: the marker cannot come back in 0.1 s
        with pytest.raises(DriveTimeout, match="could not resynchronise"):
            drive.query("*IDN?")
        assert not drive.in_step
        assert _first_answer(drive, "*IDN?").startswith("usmdrive,")


def test_host_prompt_never_prints_a_late_reply_for_the_next_line(port: str) -> None:
    lines = f"SYST:STEP {SLOW_STEP_S};:SYST:TIME?\n*IDN?\nSYST:TIME?;*OPC?\n"
    out, err = io.StringIO(), io.StringIO()
    with DriveClient(port, timeout=SHORT_TIMEOUT_S, resync_timeout=60.0) as drive:
        status = host_cmd.session(drive, io.StringIO(lines), out, err, interactive=False)
    assert status == 0
    assert err.getvalue().startswith("timeout: no reply to 'SYST:STEP"), err.getvalue()
    printed = out.getvalue().splitlines()
    assert len(printed) == 2, printed
    assert printed[0].startswith("usmdrive,USM-DV emulator,"), printed
    assert printed[1] == f"{float(SLOW_STEP_S)};1"


@pytest.mark.slow
def test_the_issue_repro_three_minute_step_then_identity(port: str) -> None:
    # the report's exact case: 0.3 s timeout, 180 s stepped; *IDN? once returned 540.0
    with DriveClient(port, timeout=0.3) as drive:
        with pytest.raises(DriveTimeout):
            drive.query("SYST:STEP 60;STEP 60;STEP 60;:SYST:TIME?")
        assert _first_answer(drive, "*IDN?", 600.0).startswith("usmdrive,")
        assert drive.query("SYST:TIME?") == "180.0"
