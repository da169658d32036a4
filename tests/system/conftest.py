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
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
        )
        assert self.proc.stdout is not None
        self.port = self.proc.stdout.readline().strip()
        if not self.port:
            err = self.proc.stderr.read() if self.proc.stderr else ""
            raise RuntimeError(f"serve did not print a port: {err}")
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
        err = stop_process(self.proc, 20.0)
        return self.proc.returncode, err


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
