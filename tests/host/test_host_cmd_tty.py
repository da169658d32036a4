"""``usmdrive host`` with a person at a terminal: prompt, line editing history, Ctrl-C."""

from __future__ import annotations

import contextlib
import os
import select
import subprocess
import sys
import time
from collections.abc import Iterator

import pytest

# The child is a session leader (start_new_session); it first makes stdin (the
# test's pty) its controlling terminal so Ctrl-C raises SIGINT as for a person.
# Done in the child's own code: preexec_fn is unsafe with the server thread running.
HOST_MAIN = (
    "import fcntl, termios; fcntl.ioctl(0, termios.TIOCSCTTY, 0); "
    "import sys, argparse; from usmdrive.commands import host_cmd as h; "
    "p = argparse.ArgumentParser(); h.add_arguments(p); "
    "sys.exit(h.run(p.parse_args(sys.argv[1:])))"
)


def _settle(fd: int, quiet: float = 0.2) -> None:
    """Read terminal output until none came for ``quiet`` s.

    CPython's readline loop notices a signal only while it sits in ``select``; a
    Ctrl-C that lands while it is still handling the previous key is seen only at
    the next key. A person never types that fast; the test must not either.
    """
    while select.select([fd], [], [], quiet)[0]:
        try:
            os.read(fd, 4096)
        except OSError:
            return


def _read_until(fd: int, expected: bytes, limit: float = 10.0) -> bytes:
    """Terminal output until ``expected`` shows up (or ``limit`` s pass)."""
    seen = b""
    deadline = time.monotonic() + limit
    while expected not in seen and time.monotonic() < deadline:
        ready, _, _ = select.select([fd], [], [], 0.1)
        if ready:
            try:
                seen += os.read(fd, 4096)
            except OSError:
                break
    return seen


@contextlib.contextmanager
def _host_on_a_terminal(*argv: str) -> Iterator[tuple[int, subprocess.Popen]]:
    """``usmdrive host ARGV`` with a pty as its controlling terminal: (our end, process)."""
    terminal, person = os.openpty()
    proc = subprocess.Popen(
        [sys.executable, "-c", HOST_MAIN, *argv],
        stdin=person,
        stdout=person,
        stderr=person,
        start_new_session=True,
    )
    os.close(person)
    try:
        yield terminal, proc
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        os.close(terminal)


@pytest.mark.parametrize("ending", [b"\x04", b"quit\r"])
def test_terminal_session_prompts_recalls_history_and_exits_cleanly(
    drive_on_pty, tmp_path, ending
) -> None:
    path, _ = drive_on_pty({"*IDN?": "ACME,USM,1,2"})
    history = tmp_path / "history"
    with _host_on_a_terminal(path, "--history", str(history)) as (terminal, proc):
        assert b"usmdrive> " in _read_until(terminal, b"usmdrive> ")
        os.write(terminal, b"*IDN?\r")
        reply_then_prompt = b"ACME,USM,1,2\r\nusmdrive> "
        assert reply_then_prompt in _read_until(terminal, reply_then_prompt)
        os.write(terminal, b"\x1b[A")  # up arrow: readline recalls the last line
        assert b"*IDN?" in _read_until(terminal, b"*IDN?")
        os.write(terminal, b"\x15")  # erase it again
        _settle(terminal)
        os.write(terminal, ending)
        assert proc.wait(timeout=10) == 0
    assert "*IDN?" in history.read_text()


def test_ctrl_c_at_the_prompt_cancels_the_line_and_ctrl_d_quits(drive_on_pty) -> None:
    path, double = drive_on_pty({"*IDN?": "ACME,USM,1,2"})
    with _host_on_a_terminal(path) as (terminal, proc):
        assert b"usmdrive> " in _read_until(terminal, b"usmdrive> ")
        os.write(terminal, b"*RST")  # typed, never entered
        _settle(terminal)
        os.write(terminal, b"\x03")
        # a fresh prompt, and the session still answers
        assert b"usmdrive> " in _read_until(terminal, b"usmdrive> ")
        _settle(terminal)
        assert proc.poll() is None
        os.write(terminal, b"*IDN?\r")
        assert b"ACME,USM,1,2" in _read_until(terminal, b"ACME,USM,1,2")
        _settle(terminal)
        os.write(terminal, b"\x04")
        assert proc.wait(timeout=10) == 0
    assert "*RST" not in double.commands
