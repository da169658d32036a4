"""``python -m usmdrive ...`` in a subprocess, its stderr on a terminal as a user's is.

The terminal has a size (24 x 80), so progress bars draw; stdout is a pipe. Both are
read by threads as they come, so a test can wait for a line (a served port, a progress
count, a file) and then signal the process, as a user pressing Ctrl-C would.
"""

from __future__ import annotations

import fcntl
import os
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path


class CliProcess:
    """A running ``usmdrive`` command.

    Parameters
    ----------
    argv : sequence of str
        The arguments after ``usmdrive``.
    cwd : Path
        Working directory (where relative output paths land).
    stdin : str, optional
        Text written to the command's stdin, then closed; default no input (closed).
    """

    def __init__(self, argv: Sequence[str], cwd: Path, stdin: str | None = None) -> None:
        master, slave = os.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))
        self.argv = list(argv)
        self._out: list[str] = []
        self._err = bytearray()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", *argv],
            cwd=cwd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=slave,
            text=True,
        )
        os.close(slave)
        self._readers = [
            threading.Thread(target=self._read_out, daemon=True),
            threading.Thread(target=self._read_err, args=(master,), daemon=True),
        ]
        for reader in self._readers:
            reader.start()
        assert self.proc.stdin is not None
        if stdin is not None:
            self.proc.stdin.write(stdin)
        self.proc.stdin.close()

    def _read_out(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._out.append(line)

    def _read_err(self, fd: int) -> None:
        try:
            while chunk := os.read(fd, 4096):
                self._err += chunk
        except OSError:
            pass  # EIO: the command closed the terminal
        finally:
            os.close(fd)

    @property
    def stdout(self) -> str:
        """What the command wrote to stdout so far."""
        return "".join(self._out)

    @property
    def stderr(self) -> str:
        """What the command wrote to its terminal (stderr) so far, CR LF as LF."""
        return self._err.decode("utf-8", "replace").replace("\r\n", "\n")

    def wait_for(self, ready: Callable[[CliProcess], bool], timeout_s: float = 120.0) -> None:
        """Wait until ``ready(self)``; fails if the command ends first or time runs out."""
        deadline = time.monotonic() + timeout_s
        while not ready(self):
            if self.proc.poll() is not None:
                self.finish()
                raise AssertionError(
                    f"usmdrive {' '.join(self.argv)} ended (status "
                    f"{self.proc.returncode}) before it was ready:\n"
                    f"{self.stdout}\n{self.stderr}"
                )
            if time.monotonic() > deadline:
                self.stop(signal.SIGKILL)
                raise AssertionError(
                    f"usmdrive {' '.join(self.argv)} not ready in {timeout_s:g} s:\n{self.stderr}"
                )
            time.sleep(0.02)

    def finish(self, timeout_s: float = 120.0) -> int:
        """Wait for the command to end by itself; its exit status."""
        try:
            self.proc.wait(timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
        for reader in self._readers:
            reader.join(10)
        return self.proc.returncode

    def stop(self, sig: int = signal.SIGINT, timeout_s: float = 60.0) -> int:
        """Send ``sig`` and wait for the command to end; its exit status."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        return self.finish(timeout_s)
