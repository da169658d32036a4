"""A real ``usmdrive serve`` subprocess and what a test measures about it.

Shared by the robustness tests and ``tools/soak.py``: start the server, read the
port path it announces, open the port as a host would (pyserial), and read the
server's descriptor count and resident memory from ``/proc``.
"""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import serial

#: how long a host waits for one reply, s (a loaded machine is slow, never this slow)
REPLY_TIMEOUT_S = 20.0


@dataclass(frozen=True)
class Footprint:
    """Resources of the server process at one moment.

    Attributes
    ----------
    fds : int
        Open file descriptors (entries of ``/proc/PID/fd``).
    rss_kib : int
        Resident set size, KiB (``VmRSS`` of ``/proc/PID/status``).
    """

    fds: int
    rss_kib: int

    def __str__(self) -> str:
        return f"{self.fds} fds, RSS {self.rss_kib} KiB"


class ServeProcess:
    """``python -m usmdrive serve ARGS`` in a subprocess, stderr kept in a file.

    Parameters
    ----------
    args : list of str
        Options of ``usmdrive serve`` (``--clock virtual`` and so on).
    workdir : Path
        Working directory and where stderr is written.
    stderr : {"file", "unread-pipe", "closed-pipe"}
        ``file`` (the default) keeps stderr in a file; the others are for the tests of
        a stderr that cannot take what is written: a pipe nobody reads (drained only
        by :meth:`stop`), or a pipe whose read end is closed once the port is announced.
    preexec_fn : callable, optional
        Run in the child before ``exec`` (to set a resource limit).
    """

    def __init__(
        self,
        args: list[str],
        workdir: Path,
        *,
        stderr: str = "file",
        preexec_fn: Callable[[], None] | None = None,
    ) -> None:
        self._stderr_path = workdir / f"serve-{time.monotonic_ns()}.err"
        self._stderr = open(self._stderr_path, "w+b")  # noqa: SIM115 (closed in stop)
        self._drain: threading.Thread | None = None
        if stderr not in ("file", "unread-pipe", "closed-pipe"):
            raise ValueError(f"stderr: {stderr!r}")
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", *args],
            stdout=subprocess.PIPE,
            stderr=self._stderr if stderr == "file" else subprocess.PIPE,
            cwd=workdir,
            preexec_fn=preexec_fn,
        )
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline().decode("ascii", "replace").strip()
        if not line:
            self.proc.wait(timeout=30)
            text = self.stderr_text()
            if self.proc.stderr is not None:
                text += self.proc.stderr.read().decode("utf-8", "replace")
            self._stderr.close()
            raise RuntimeError(f"serve did not print a port: {text}")
        self.port = line
        if stderr == "closed-pipe" and self.proc.stderr is not None:
            self.proc.stderr.close()
        self.companions = self._announced_companions()

    def _announced_companions(self, wait_s: float = 0.2) -> list[str]:
        """Further paths announced right after the port (companion ports), if any."""
        assert self.proc.stdout is not None
        paths = []
        fd = self.proc.stdout.fileno()
        while select.select([fd], [], [], wait_s)[0]:
            line = self.proc.stdout.readline().decode("ascii", "replace").strip()
            if not line:
                break
            paths.append(line)
        return paths

    @property
    def pid(self) -> int:
        return self.proc.pid

    def footprint(self) -> Footprint:
        """Descriptor count and resident memory now."""
        fds = len(os.listdir(f"/proc/{self.pid}/fd"))
        rss = 0
        with open(f"/proc/{self.pid}/status", encoding="ascii") as status:
            for line in status:
                if line.startswith("VmRSS:"):
                    rss = int(line.split()[1])
        return Footprint(fds, rss)

    def baseline_footprint(self, window_s: float = 0.25) -> Footprint:
        """The footprint with the fewest descriptors over ``window_s``: the last host's
        close may still be in hand when a test starts (a baseline of 10 against a
        settled 9 failed a CI run). Taking the least only makes a leak easier to see."""
        least = self.footprint()
        deadline = time.monotonic() + window_s
        while time.monotonic() < deadline:
            time.sleep(0.05)
            now = self.footprint()
            if now.fds < least.fds:
                least = now
        return least

    def settled_footprint(self, fds: int, timeout_s: float = 2.0) -> Footprint:
        """The footprint once the descriptor count is back to ``fds`` (or after
        ``timeout_s``): a host's close is handled a moment after it happens, and a
        leak stays while a transient does not."""
        deadline = time.monotonic() + timeout_s
        now = self.footprint()
        while now.fds != fds and time.monotonic() < deadline:
            time.sleep(0.05)
            now = self.footprint()
        return now

    def host(self, timeout: float = REPLY_TIMEOUT_S, path: str | None = None) -> serial.Serial:
        """Open the port (or ``path``) as a host: 115200 8N1, pyserial."""
        return serial.Serial(path or self.port, 115200, timeout=timeout)

    def stderr_text(self) -> str:
        if not self._stderr.closed:
            self._stderr.flush()
        return self._stderr_path.read_text(encoding="utf-8", errors="replace")

    def stop(self, sig: signal.Signals = signal.SIGTERM, timeout: float = 30.0) -> int:
        """Send ``sig`` and wait; returns the exit code (kills after ``timeout`` s)."""
        if self.proc.poll() is None:
            if self.proc.stderr is not None and not self.proc.stderr.closed:
                # An unread pipe: drain it from here on, so stopping never waits on it.
                self._drain = threading.Thread(target=self.proc.stderr.read, daemon=True)
                self._drain.start()
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        if self.proc.stdout is not None:
            self.proc.stdout.close()
        if self._drain is not None:
            self._drain.join(timeout=10)
        if self.proc.stderr is not None and not self.proc.stderr.closed:
            self.proc.stderr.close()
        self._stderr.close()
        return self.proc.returncode


def serve_once(workdir: Path, *args: str) -> subprocess.CompletedProcess[str]:
    """``usmdrive serve --clock virtual ARGS`` run to completion: for starts that must
    fail (and so exit at once); its output is read by ``communicate``."""
    return subprocess.run(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", *args],
        cwd=workdir,
        capture_output=True,
        text=True,
        timeout=60,
        stdin=subprocess.DEVNULL,
        check=False,
    )


def query(host: serial.Serial, line: str) -> str:
    """Send one line, return its one reply line (without LF); fails on a timeout."""
    host.write(line.encode("ascii") + b"\n")
    reply = host.readline()
    if not reply.endswith(b"\n"):
        raise AssertionError(f"no reply to {line!r} (got {reply!r})")
    return reply[:-1].decode("ascii")


def errors(host: serial.Serial) -> list[int]:
    """Pop the whole error queue (``SYST:ERR:ALL?``); the codes, oldest first, 0 if empty."""
    reply = query(host, "SYST:ERR:ALL?")
    codes = []
    for item in reply.split(","):
        item = item.strip()
        if item.lstrip("+-").isdigit():
            codes.append(int(item))
    return codes
