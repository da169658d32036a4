"""An emulator (or any pty server) in a subprocess, as a host's tools start one.

The server prints its port alone on the first line of stdout; it ends at SIGTERM (and,
if it watches a stdin pipe, when that closes).
"""

from __future__ import annotations

import subprocess
from typing import IO

from usmdrive.errors import UsmdriveError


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
    """
    proc = subprocess.Popen(cmd, stdin=stdin, stdout=subprocess.PIPE, stderr=stderr, text=True)
    assert proc.stdout is not None
    port = proc.stdout.readline().strip()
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
