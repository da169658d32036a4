"""A live ``usmdrive serve --clock virtual`` reached through its pty with pyserial, as a host."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import serial

from tests.stderr_file import StderrFile
from usmdrive.host.replies import split_units
from usmdrive.testing.plugin import stop_process

#: reply timeout; the longest line the fuzz tests send steps a second of simulated time, s
REPLY_TIMEOUT_S = 30.0
#: digits after the count of a resynchronisation marker, so no other reply equals one
MARKER_SUFFIX = "7310591"


class LiveDrive:
    """A running emulator process and a serial connection to it.

    Parameters
    ----------
    cwd : Path
        Working directory of the process (a temporary directory).
    """

    def __init__(self, cwd: Path) -> None:
        self._stderr = StderrFile()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"],
            stdout=subprocess.PIPE,
            stderr=self._stderr.handle,
            text=True,
            cwd=cwd,
        )
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        if not self.port:
            self.proc.communicate(timeout=30)
            err = self._stderr.text().strip()
            raise RuntimeError(f"usmdrive serve did not print a port: {err}")
        self.serial = self._open()
        #: lines sent since start, for the report of a failing example
        self.sent = 0
        #: resynchronisation markers used so far
        self.markers = 0

    def _open(self) -> serial.Serial:
        return serial.Serial(self.port, 115200, timeout=REPLY_TIMEOUT_S)

    def reconnect(self, gap_s: float = 0.0) -> None:
        """Close the port and open it again ``gap_s`` seconds later, as a host
        restarting would."""
        self.serial.close()
        time.sleep(gap_s)
        self.serial = self._open()

    def send(self, data: bytes) -> None:
        """Write raw bytes."""
        self.serial.write(data)
        self.sent += 1

    def read_replies(self, count: int) -> list[str]:
        """Read ``count`` reply lines (LF removed); a missing one fails the test."""
        lines = []
        for _ in range(count):
            raw = self.serial.readline()
            assert raw.endswith(b"\n"), f"reply {len(lines) + 1} of {count} missing: {raw!r}"
            lines.append(raw[:-1].decode("ascii"))
        return lines

    def read_units(self, count: int) -> list[str]:
        """Read the response message of one line whose ``count`` queries all succeed:
        one line (none when ``count`` is 0), its units split at ``;`` (IEEE 488.2 8.4)."""
        if count == 0:
            return []
        (message,) = self.read_replies(1)
        units = split_units(message)
        assert len(units) == count, f"{count} response units expected, got {message!r}"
        return units

    def sync(self) -> None:
        """``*OPC?`` on a line of its own: every earlier reply must have been read already."""
        self.send(b"*OPC?\n")
        reply = self.serial.readline()
        assert reply == b"1\n", f"unexpected reply before the *OPC? sync: {reply!r}"

    def resync(self) -> None:
        """Skip whatever replies are still unread (an example that failed mid-line)."""
        self.markers += 1
        marker = f"{self.markers}{MARKER_SUFFIX}".encode("ascii")
        self.send(b"\n:SYST:ECHO? " + marker + b"\n")
        while True:
            raw = self.serial.readline()
            assert raw.endswith(b"\n"), f"no reply while resynchronising: {raw!r}"
            if raw == marker + b"\n":
                return

    def alive(self) -> bool:
        """Whether the emulator process still runs."""
        return self.proc.poll() is None

    def close(self) -> str:
        """Stop the emulator; returns its stderr."""
        if not self.serial.closed:
            self.serial.close()
        stop_process(self.proc, 20.0)
        err = self._stderr.text()
        self._stderr.close()
        return err
