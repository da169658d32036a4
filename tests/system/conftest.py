"""A live ``usmdrive serve`` in a subprocess, reached through its pty with pyserial."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial

from usmdrive.testing.plugin import stop_process


class Served:
    """A running emulator process and a serial connection to it."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        # stderr to a file: an unread pipe would fill while the tests run.
        self._stderr = open(cwd / f"serve-{id(self)}.err", "w+")  # noqa: SIM115 (closed in close)
        self._err_text = ""
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", *args],
            stdout=subprocess.PIPE,
            stderr=self._stderr,
            text=True,
            cwd=cwd,
        )
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        if not self.port:
            self.proc.wait(timeout=30)
            raise RuntimeError(f"serve did not print a port: {self._stderr_text()}")
        self.serial = serial.Serial(self.port, 115200, timeout=20)

    def write(self, line: str) -> None:
        self.serial.write(line.encode("ascii") + b"\n")

    def query(self, line: str) -> str:
        self.write(line)
        reply = self.serial.readline()
        assert reply.endswith(b"\n"), f"no reply to {line!r}: {reply!r}"
        return reply.decode("ascii").rstrip("\n")

    def error(self) -> str:
        return self.query("SYST:ERR?")

    def fds(self) -> int:
        return len(os.listdir(f"/proc/{self.proc.pid}/fd"))

    def close(self) -> tuple[int, str]:
        if not self.serial.closed:
            self.serial.close()
        stop_process(self.proc, 20.0)
        return self.proc.returncode, self._stderr_text()

    def _stderr_text(self) -> str:
        """What the server wrote to stderr (read once; the file is closed then)."""
        if not self._stderr.closed:
            self._stderr.seek(0)
            self._err_text = self._stderr.read()
            self._stderr.close()
        return self._err_text


@pytest.fixture
def served(tmp_path: Path) -> Iterator[Served]:
    s = Served(["--clock", "virtual"], tmp_path)
    yield s
    s.close()


@pytest.fixture(scope="module")
def served_module(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    s = Served(["--clock", "virtual"], tmp_path_factory.mktemp("serve"))
    yield s
    s.close()
