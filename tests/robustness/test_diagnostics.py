"""stderr that cannot take the notes never blocks or kills the server (issue 14.2)."""

from __future__ import annotations

import os
import time

import serial

from tests.robustness.serve_process import ServeProcess, query
from usmdrive.diagnostics import Diagnostics, DiagnosticStream

#: fault notes the control port is made to write: about 150 KiB, more than a pipe holds
NOTES = 4000
#: control-port commands per line (each one a note), under the 256-byte line limit
PER_LINE = 10


def _fill(fd: int) -> int:
    """Write to the non-blocking pipe ``fd`` until it is full; returns the bytes written."""
    os.set_blocking(fd, False)
    total = 0
    try:
        while True:
            total += os.write(fd, b"x" * 4096)
    except BlockingIOError:
        pass
    os.set_blocking(fd, True)
    return total


def test_a_full_pipe_drops_lines_counts_them_and_says_so_when_it_drains() -> None:
    read_end, write_end = os.pipe()
    try:
        diagnostics = Diagnostics(write_end)
        assert diagnostics.line("first")
        held = _fill(write_end)
        started = time.monotonic()
        for index in range(100):
            assert not diagnostics.line(f"note {index}")
        assert time.monotonic() - started < 1.0  # never waited on the pipe
        assert diagnostics.dropped == 100
        os.set_blocking(read_end, False)
        drained = b""
        while len(drained) < held + 6:
            drained += os.read(read_end, 65536)
        assert drained[:6] == b"first\n"
        assert diagnostics.line("after")
        text = os.read(read_end, 65536).decode()
        assert text == (
            "usmdrive: 100 diagnostic lines dropped (stderr could not take them)\nafter\n"
        )
        diagnostics.close()
        assert os.read(read_end, 65536) == b"usmdrive: 100 diagnostic lines dropped in all\n"
    finally:
        os.close(read_end)
        os.close(write_end)


def test_a_pipe_without_reader_drops_lines_without_raising() -> None:
    read_end, write_end = os.pipe()
    os.close(read_end)
    try:
        diagnostics = Diagnostics(write_end)
        stream = DiagnosticStream(diagnostics)
        stream.write("usmdrive: fault clear all\npartial ")  # EPIPE, not BrokenPipeError
        stream.write("rest\n")
        stream.flush()
        diagnostics.close()
        assert diagnostics.dropped == 2 and diagnostics.written == 0
    finally:
        os.close(write_end)


def _flood_fault_notes(server: ServeProcess, control_path: str) -> None:
    """Make the server write :data:`NOTES` fault notes, through its control port."""
    # A write timeout: a server blocked on stderr stops reading, and the test must fail,
    # not hang.
    with serial.Serial(control_path, 115200, timeout=20, write_timeout=20) as control:
        line = ";".join(["FAULT:CLE ALL"] * PER_LINE).encode("ascii") + b"\n"
        for _ in range(NOTES // PER_LINE):
            control.write(line)
        # The control port answers after every earlier note was written (or dropped).
        assert query(control, "*OPC?") == "1"


def _start_with_control(start_server, tmp_path, stderr: str) -> tuple[ServeProcess, str]:
    control = str(tmp_path / "usm-control")
    return start_server("--clock", "virtual", "--control", control, stderr=stderr), control


def test_stderr_an_unread_pipe_does_not_stop_either_port(start_server, tmp_path) -> None:
    server, control = _start_with_control(start_server, tmp_path, "unread-pipe")
    _flood_fault_notes(server, control)
    with server.host(timeout=10) as host:
        assert query(host, "*IDN?").startswith("usmdrive,")
        assert query(host, "SYST:ERR?") == '0,"No error"'
    assert server.proc.poll() is None
    assert server.stop() == 0


def test_stderr_closed_does_not_kill_the_server(start_server, tmp_path) -> None:
    server, control = _start_with_control(start_server, tmp_path, "closed-pipe")
    _flood_fault_notes(server, control)
    with server.host(timeout=10) as host:
        assert query(host, "*IDN?").startswith("usmdrive,")
    assert server.proc.poll() is None, "serve exited after a note to a closed stderr"
    assert server.stop() == 0
