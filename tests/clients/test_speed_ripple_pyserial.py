"""``MEAS:SPE:RIPP?`` read with pyserial (CR/LF line ends) from a live ``usmdrive serve``."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from usmdrive.testing.plugin import stop_process


@pytest.fixture
def port(tmp_path: Path) -> Iterator[serial.Serial]:
    with (tmp_path / "serve.err").open("w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"],
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            cwd=tmp_path,
        )
        try:
            assert proc.stdout is not None
            name = proc.stdout.readline().strip()
            assert name, (tmp_path / "serve.err").read_text()
            link = serial.Serial(name, 115200, timeout=60)
            try:
                yield link
            finally:
                link.close()
        finally:
            proc.stdout.close()  # type: ignore[union-attr]
            stop_process(proc, 20.0)


def _query(link: serial.Serial, line: str) -> str:
    link.write(line.encode("ascii") + b"\r\n")
    reply = link.readline()
    assert reply.endswith(b"\n"), f"no reply to {line!r}: {reply!r}"
    return reply.decode("ascii").strip()


def _ripple_after(link: serial.Serial, mode: str) -> tuple[float, float]:
    """(ripple %, speed rpm) after 2 s of running ``mode`` at 0.1 N*m."""
    link.write(f"*RST;:MODE {mode};:LOAD:TORQ 0.1;:OUTP ON;:SYST:STEP 2\r\n".encode())
    return float(_query(link, "MEAS:SPE:RIPP?")), float(_query(link, "MEAS:SPE?"))


def test_the_differential_drive_ripples_and_the_stator_alone_does_not(port) -> None:
    assert float(_query(port, "MEAS:SPE:RIPP?")) == 0.0  # at rest
    diff, diff_speed = _ripple_after(port, "DIFF")
    stat, stat_speed = _ripple_after(port, "STAT")
    assert 0.0 < diff_speed < stat_speed
    # counter-running waves ripple (5.3 % here with the shipped set, 4.9 % after a change
    # of 7e-14 in the layer's stiffness); ten times a single wave's 0.1 %
    assert diff > 1.0
    assert stat < 0.5
    # *RST forgets the readings: the rotor is at rest, no ripple
    port.write(b"*RST\r\n")
    assert float(_query(port, "MEAS:SPE:RIPP?")) == 0.0
    assert _query(port, "SYST:ERR?").startswith("0,")
