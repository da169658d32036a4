"""Suite-wide set-up: the numeric kernels compiled once, before any test runs; and no
process the suite started outlives it."""

from __future__ import annotations

import contextlib
import os
import signal
import time
import uuid
from pathlib import Path

import pytest

from tests.processes import running
from usmdrive import jit

#: set in the environment of the run; every worker, server and tool the tests start
#: inherits it (unless a test builds an environment from nothing)
SESSION_MARK = "USMDRIVE_TEST_SESSION"
#: how long the run's processes may take to end once the tests are done, s
LEFT_RUNNING_S = 15.0


def pytest_configure(config: pytest.Config) -> None:
    # In the controlling process only (an xdist worker has ``workerinput``): with a cold
    # numba cache, every worker and every server a test starts would otherwise compile
    # the same kernels at once, on the same two cores.
    if hasattr(config, "workerinput"):
        return
    # a mark of this run's own, even inside another run (a test running pytest): each
    # run looks only for what it started itself
    os.environ[SESSION_MARK] = uuid.uuid4().hex
    jit.compile_kernels(every=True)


def _started_by_this_run(mark: str) -> list[tuple[int, str]]:
    """Processes other than this one whose environment carries this run's mark."""
    needle = f"{SESSION_MARK}={mark}".encode()
    return running(lambda proc: needle in (proc / "environ").read_bytes().split(b"\0"))


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    # A server left running by a test ticks on after the run, and slows every run and
    # measurement after it: the run fails, and what was left is ended.
    if hasattr(session.config, "workerinput") or not Path("/proc").is_dir():
        return
    mark = os.environ.get(SESSION_MARK)
    if mark is None:
        return
    deadline = time.monotonic() + LEFT_RUNNING_S
    while (left := _started_by_this_run(mark)) and time.monotonic() < deadline:
        time.sleep(0.1)
    if not left:
        return
    reporter = session.config.pluginmanager.get_plugin("terminalreporter")
    lines = [f"  {pid}: {line[:200]}" for pid, line in left]
    message = "\nprocesses the tests started are still running (ended now):\n" + "\n".join(lines)
    if reporter is not None:
        reporter.write_line(message, red=True)
    for pid, _ in left:
        with contextlib.suppress(ProcessLookupError):
            os.kill(pid, signal.SIGKILL)
    session.exitstatus = pytest.ExitCode.TESTS_FAILED
