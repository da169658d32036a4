"""Replies go to the host that asked; only the last close of the port is a host leaving.

Against a live ``usmdrive serve --clock virtual`` with pyserial as the host, ``stty``
and bare opens as the processes that look at a port without using it.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.robustness.serve_process import ServeProcess, query

#: simulated seconds of the leaving host's step: seconds of computation with the
#: output off, so the next host opens while it still runs
LONG_STEP_S = 30
#: the next host opens this long after the last one closed, s
HANDOVER_GAP_S = 0.5
#: how long a wrong discard is given to happen, s
SETTLE_S = 0.3


@pytest.fixture
def served(tmp_path: Path) -> Iterator[ServeProcess]:
    server = ServeProcess(["--clock", "virtual", "--control", str(tmp_path / "control")], tmp_path)
    try:
        yield server
    finally:
        code = server.stop()
        assert code == 0, server.stderr_text()


def test_a_new_host_never_reads_the_replies_of_the_host_before_it(served: ServeProcess) -> None:
    # Host A asks for a long step and two queries and closes at once; host B opens
    # while the step still runs and asks for its identity.
    with served.host() as leaving:
        leaving.write(f"SYST:STEP {LONG_STEP_S}\nMEAS:SPE?\nSYST:TIME?\n".encode("ascii"))
        leaving.flush()
        time.sleep(0.1)  # the bytes are read before the port closes
    time.sleep(HANDOVER_GAP_S)
    with served.host() as arriving:
        assert query(arriving, "*IDN?").startswith("usmdrive,")
        # A's line did run to its end; its replies went nowhere.
        assert float(query(arriving, "SYST:TIME?")) == pytest.approx(LONG_STEP_S)
        assert query(arriving, "SYST:ERR?") == '0,"No error"'
        arriving.timeout = 0.5
        assert arriving.read(100) == b""  # nothing else is waiting


def _look_at_the_port(path: str) -> None:
    """What a port probe or ``stty -F`` does: open, no I/O, close."""
    for flags in (os.O_RDONLY, os.O_WRONLY, os.O_RDWR):
        os.close(os.open(path, flags | os.O_NOCTTY | os.O_NONBLOCK))
    stty = shutil.which("stty")
    if stty is not None:
        result = subprocess.run([stty, "-F", path], capture_output=True, text=True, timeout=30)
        assert result.returncode == 0, result.stderr


def test_opening_and_closing_the_port_beside_the_host_changes_nothing(
    served: ServeProcess, tmp_path: Path
) -> None:
    with served.host() as host, served.host(path=str(tmp_path / "control")) as control:
        control.write(b"FAULT:INJ LINE:DEL,0.05\n")
        assert query(control, "*OPC?") == "1"
        host.write(b"*IDN?\nFREQ 47")  # a reply now held for 50 ms, then half a line
        host.flush()
        time.sleep(SETTLE_S)
        _look_at_the_port(served.port)
        time.sleep(SETTLE_S)
        host.write(b"000\nSYST:STEP 0.1\n")  # the line completed; time passes the delay
        assert host.readline().startswith(b"usmdrive,")  # the held reply was kept
        control.write(b"FAULT:CLE LINE:DEL\n")
        assert query(control, "*OPC?") == "1"
        assert float(query(host, "FREQ?")) == pytest.approx(47000, abs=10)
        assert query(host, "SYST:ERR?") == '0,"No error"'  # "000" never ran alone
