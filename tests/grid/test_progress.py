"""The progress bar is drawn on a terminal's stderr, and only there."""

from __future__ import annotations

import os
import pty
import select
import subprocess
import sys

import pytest

ARGS = ["sweep", "grid", "--mode", "STAT", "--drive", "ideal", "--freq", "47000:48000:50"]


def _run_on_a_pty(argv: list[str], columns: int) -> bytes:
    import fcntl
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, columns, 0, 0))
    proc = subprocess.Popen([sys.executable, "-m", "usmdrive", *argv],
                            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    out = b""
    while True:
        ready, _, _ = select.select([master], [], [], 1.0)
        if ready:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # the child closed its end
                break
            if not chunk:
                break
            out += chunk
        elif proc.poll() is not None:
            break
    os.close(master)
    assert proc.wait(timeout=60) == 0
    return out


@pytest.mark.parametrize("columns", [100, 0])
def test_a_terminal_gets_a_bar(tmp_path, columns) -> None:
    out = _run_on_a_pty([*ARGS, "--out", str(tmp_path / "g.csv")], columns)
    assert b"grid:" in out and b"/21 [" in out
    assert b"21 points computed" in out


def test_quiet_draws_none(tmp_path) -> None:
    out = _run_on_a_pty([*ARGS, "--out", str(tmp_path / "g.csv"), "--quiet"], 100)
    assert out == b""
