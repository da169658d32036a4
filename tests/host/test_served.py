"""A served emulator never outlives the one who started it (usmdrive.host.served)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from tests.processes import state

from usmdrive.host.served import start_served, stop_process

#: a server that notes its pid, then takes its time to print a port (or never does)
SLOW_SERVER = (
    "import os, sys, time\n"
    "open(sys.argv[1], 'w').write(str(os.getpid()))\n"
    "time.sleep(float(sys.argv[2]))\n"
    "print('/dev/null', flush=True)\n"
    "time.sleep(600)\n"
)


def _gone(pid: int, within_s: float = 10.0) -> bool:
    """The process has ended (a zombie nobody has reaped yet counts as ended)."""
    deadline = time.monotonic() + within_s
    while True:  # looked at once at least
        try:
            if state(Path(f"/proc/{pid}")) in ("Z", "X"):
                return True
        except FileNotFoundError:
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(0.02)


def _pid_from(path: Path) -> int:
    deadline = time.monotonic() + 30
    while not (path.exists() and path.read_text()):
        assert time.monotonic() < deadline, "the server never started"
        time.sleep(0.01)
    return int(path.read_text())


class _InterruptError(Exception):
    pass


def test_an_interrupt_while_the_server_starts_stops_it(tmp_path: Path) -> None:
    pid_file = tmp_path / "pid"

    def interrupt(signum, frame):
        raise _InterruptError

    previous = signal.signal(signal.SIGALRM, interrupt)
    try:
        signal.setitimer(signal.ITIMER_REAL, 1.0)  # inside the server's 30 s wait
        with pytest.raises(_InterruptError):
            start_served([sys.executable, "-c", SLOW_SERVER, str(pid_file), "30"])
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    server = _pid_from(pid_file)
    try:
        assert _gone(server, within_s=0.0)  # stopped and reaped before the raise
    finally:
        if not _gone(server, within_s=0.0):
            os.kill(server, signal.SIGKILL)  # a failed test leaves nothing running


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl(PR_SET_PDEATHSIG)")
def test_a_server_ends_when_its_starter_is_killed_outright(tmp_path: Path) -> None:
    pid_file = tmp_path / "pid"
    starter_code = (
        "import sys\n"
        "from usmdrive.host.served import start_served\n"
        "proc, port = start_served([sys.executable, '-c', sys.argv[1], sys.argv[2], '0'])\n"
        "print(port, flush=True)\n"
        "sys.stdin.read()\n"  # until the test kills it
    )
    starter = subprocess.Popen(
        [sys.executable, "-c", starter_code, SLOW_SERVER, str(pid_file)],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
    )
    try:
        assert starter.stdout is not None
        assert starter.stdout.readline().strip() == "/dev/null"
        server = _pid_from(pid_file)
        assert not _gone(server, within_s=0.2)  # it serves while its starter lives
        starter.kill()  # no finally, no stop_process: only the kernel can tell it
        starter.wait(10)
        assert _gone(server)
    finally:
        if starter.poll() is None:
            stop_process(starter)
        if pid_file.exists() and pid_file.read_text():
            server = int(pid_file.read_text())
            if not _gone(server, within_s=0.0):
                os.kill(server, signal.SIGKILL)  # a failed test leaves nothing running


def test_the_start_runs_no_fork_handlers_in_the_starter(tmp_path: Path) -> None:
    # A fork (which a preexec_fn forces) runs the starter's fork handlers, and a Ctrl-C
    # that lands in one is ignored: the doc-command test of `usmdrive bench` once saw
    # its SIGINT lost there, and the bench ran to the end.
    calls = []
    os.register_at_fork(after_in_parent=lambda: calls.append("fork"))
    proc, port = start_served([sys.executable, "-c", SLOW_SERVER, str(tmp_path / "pid"), "0"])
    try:
        assert port == "/dev/null"
        assert calls == []
    finally:
        stop_process(proc)
