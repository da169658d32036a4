"""``DriveClient``'s clock helpers against live ``usmdrive serve`` processes."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator

import pytest

from usmdrive.errors import UsageError
from usmdrive.host import ClockMismatchError, DriveClient, DriveError


@pytest.fixture(params=["real", "virtual"])
def served(request: pytest.FixtureRequest) -> Iterator[tuple[str, str]]:
    """(clock, port) of a live emulator."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", request.param],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert proc.stdout is not None
        yield request.param, proc.stdout.readline().strip()
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def test_clock_helpers_name_the_servers_clock_and_refuse_the_other(served) -> None:
    clock, port = served
    with DriveClient(port) as drive:
        assert drive.clock() == {"real": "REAL", "virtual": "VIRT"}[clock]
        drive.require_clock(virtual=clock == "virtual")  # agrees: nothing raised
        with pytest.raises(UsageError) as info:
            drive.require_clock(virtual=clock != "virtual", flag="--virtual")
        sentence = str(info.value)
        assert "real clock" in sentence and "virtual clock" in sentence
        assert ("add --virtual" if clock == "virtual" else "drop --virtual") in sentence
        if clock == "virtual":
            drive.step(0.01)
            assert drive.time() == 0.01
            return
        with pytest.raises(ClockMismatchError) as step:
            drive.step(0.01)
        assert isinstance(step.value, DriveError) and step.value.code == -221
        assert "runs the real clock (SYST:CLOC? REAL)" in str(step.value)
        assert "--clock virtual" in str(step.value)
        assert drive.next_error() == (0, "No error")  # the -221 was taken off the queue


def test_step_and_query_is_one_line_of_settings_step_and_queries(served) -> None:
    clock, port = served
    with DriveClient(port) as drive:
        if clock == "real":
            with pytest.raises(ClockMismatchError) as step:
                drive.step_and_query(0.01, "SYST:TIME?", first="FREQ 50000")
            assert step.value.code == -221
            assert drive.next_error() == (0, "No error")
            return
        drive.reset()
        # the setting is applied, then the step, then the queries see the state after it
        # (50 kHz is a whole count of the PWM clock: produced as requested)
        assert drive.step_and_query(0.01, "FREQ?;:SYST:TIME?", first="FREQ 50000") == (
            "50000.0;0.01"
        )
        # a common query starts the queries: no colon before it
        assert drive.step_and_query(0.01, "*OPC?;:SYST:TIME?") == "1;0.02"
        # unchecked, and a line that asks the error queue itself: the same message
        assert drive.step_and_query(0.01, "SYST:TIME?", check=False) == "0.03"
        assert drive.step_and_query(0.01, "SYST:ERR?;:SYST:TIME?") == '0,"No error";0.04'


@pytest.fixture
def virtual_drive(served) -> Iterator[DriveClient]:
    """A client of the virtual-clock emulator at *RST (the real clock's case is skipped)."""
    clock, port = served
    if clock == "real":
        pytest.skip("the step is refused on the real clock")
    with DriveClient(port) as drive:
        drive.reset()
        yield drive


def test_step_and_query_raises_for_a_setting_that_errored_and_stays_in_step(
    virtual_drive: DriveClient,
) -> None:
    drive = virtual_drive
    with pytest.raises(DriveError) as refused:
        drive.step_and_query(0.01, "SYST:TIME?", first="FREQ 99999")
    assert refused.value.code == -222
    assert drive.in_step
    # each command stands alone: the step ran, the frequency kept its value
    assert drive.query("SYST:TIME?;:FREQ?") == "0.01;47505.93824228029"  # *RST's
    with pytest.raises(UsageError):
        drive.step_and_query(0.01, "SYST:TIME?", first="FREQ?")
    with pytest.raises(UsageError):
        drive.step_and_query(0.01, "FREQ 47000")


def test_step_and_query_near_the_line_limit_keeps_its_sentinel_apart(
    virtual_drive: DriveClient,
) -> None:
    drive = virtual_drive
    tail = ";:SYST:STEP 0.01;:SYST:TIME?"
    # a line the drive runs, but not with ;:SYST:ERR? appended (past 256 bytes)
    first = " " * (250 - len(tail) - len("FREQ 50000")) + "FREQ 50000"
    assert drive.step_and_query(0.01, "SYST:TIME?", first=first) == "0.01"
    # a line the drive discards whole: its error, not a timeout
    with pytest.raises(DriveError) as refused:
        drive.step_and_query(0.01, "SYST:TIME?", first=" " * 250 + "FREQ 50000")
    assert refused.value.code == -363
    assert drive.query("SYST:TIME?;:FREQ?") == "0.01;50000.0"
