"""An emulator (or any pty server) in a subprocess, as a host's tools start one.

The server prints its port alone on the first line of stdout; it ends at SIGTERM (and,
if it watches a stdin pipe, when that closes). It never outlives the one who started
it: an exception while waiting for its port stops it, and on Linux the kernel sends it
SIGTERM when its starter's thread ends, however it ends (a starter killed outright runs
no ``finally``). A real-clock emulator left behind ticks a thousand times a second for
as long as the machine runs.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from typing import IO

from usmdrive.errors import UsmdriveError

#: prctl(2) option: the signal the calling process gets when its parent thread ends
PR_SET_PDEATHSIG = 1


def _load_prctl() -> Callable[..., int] | None:
    if not sys.platform.startswith("linux"):
        return None
    try:
        return ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None


#: loaded before any fork: the child between fork and exec only calls it
_PRCTL = _load_prctl()


def _ends_with_starter(starter_pid: int) -> None:
    """In the child, before exec: SIGTERM when the starting thread ends.

    Run between fork and exec, where another thread of the starter may have held a lock
    at the fork: it only makes two system calls (no import, no lock, no allocation a
    lock guards), which is what keeps a ``preexec_fn`` safe there.
    """
    assert _PRCTL is not None
    _PRCTL(PR_SET_PDEATHSIG, signal.SIGTERM)
    if os.getppid() != starter_pid:  # the starter ended before the request was made
        os._exit(1)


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
    starter = os.getpid()
    proc = subprocess.Popen(
        cmd,
        stdin=stdin,
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        preexec_fn=None if _PRCTL is None else lambda: _ends_with_starter(starter),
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
