"""An emulator (or any pty server) in a subprocess, as a host's tools start one.

The server prints its port alone on the first line of stdout; it ends at SIGTERM (and,
if it watches a stdin pipe, when that closes). It never outlives the one who started
it: an exception while waiting for its port stops it, and on Linux the kernel sends it
SIGTERM when its starter's thread ends, however it ends (a starter killed outright runs
no ``finally``). A real-clock emulator left behind ticks a thousand times a second for
as long as the machine runs.
"""

from __future__ import annotations

import os
import subprocess
import sys
from typing import IO

from usmdrive.errors import UsmdriveError

#: Run by a child Python before the server, which it then becomes (exec): it asks the
#: kernel for SIGTERM when its parent thread ends (prctl PR_SET_PDEATHSIG = 1, kept
#: across exec), and leaves at once if that parent is gone already. A launcher rather
#: than a ``preexec_fn``: with one, the starter forks instead of spawning, runs its
#: fork handlers, and a Ctrl-C that lands in one of those is lost.
LAUNCHER = (
    "import os, signal, sys\n"
    "try:\n"
    "    import ctypes\n"
    "    ctypes.CDLL(None).prctl(1, signal.SIGTERM)\n"
    "except Exception:\n"
    "    pass\n"
    "if os.getppid() != int(sys.argv[1]):\n"
    "    sys.exit(1)\n"
    "os.execvp(sys.argv[2], sys.argv[2:])\n"
)


def _launched(cmd: list[str]) -> list[str]:
    """``cmd`` behind :data:`LAUNCHER` on Linux (unchanged elsewhere)."""
    if not sys.platform.startswith("linux"):
        return list(cmd)
    return [sys.executable, "-I", "-S", "-c", LAUNCHER, str(os.getpid()), *cmd]


def start_served(
    cmd: list[str], *, stdin: int | None = None, stderr: int | IO[str] | None = subprocess.DEVNULL
) -> tuple[subprocess.Popen[str], str]:
    """Start the server ``cmd`` and read its port.

    Parameters
    ----------
    cmd : list of str
        The server's command line.
    stdin : int or None
        ``subprocess.PIPE`` for a server that ends when its stdin closes.
    stderr : int or file or None
        Where its stderr goes (discarded by default).

    Returns
    -------
    (process, port)

    Raises
    ------
    UsmdriveError
        If it printed no port (it is stopped first).

    Notes
    -----
    The server gets SIGTERM when the thread that called this ends (Linux; see the
    module notes): call it from a thread that lives as long as the server should.
    """
    proc = subprocess.Popen(
        _launched(cmd), stdin=stdin, stdout=subprocess.PIPE, stderr=stderr, text=True
    )
    assert proc.stdout is not None
    try:
        port = proc.stdout.readline().strip()
    except BaseException:  # Ctrl-C, say, while the server starts: it goes too
        stop_process(proc)
        raise
    if not port:
        stop_process(proc)
        raise UsmdriveError(f"{' '.join(cmd[1:])} printed no port")
    return proc, port


def stop_process(process: subprocess.Popen, timeout_s: float = 30.0) -> str | None:
    """SIGTERM an emulator process, SIGKILL it if it has not exited within ``timeout_s``
    seconds; returns its stderr where that is a pipe, else None (``process.returncode``
    tells how it ended). A stdin pipe is closed, which also ends a server watching it."""
    process.terminate()
    try:
        _, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return err
