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
