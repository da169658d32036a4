"""Every stop signal cleans up; a step a stop cuts short says so; stale links
(issues 14.7 and 14.9)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time

import pytest
import serial

from tests.busy_load import write_busy_scenario
from tests.robustness.serve_process import query, serve_once
from tests.robustness.test_telemetry_log import _rows


@pytest.mark.parametrize("sig", [signal.SIGHUP, signal.SIGQUIT, signal.SIGUSR1])
def test_every_stop_signal_removes_the_links_and_flushes_the_log(
    start_server, tmp_path, sig
) -> None:
    link, control, log = tmp_path / "usm", tmp_path / "usm-control", tmp_path / "t.csv"
    server = start_server(
        "--clock", "virtual", "--link", str(link), "--control", str(control), "--log", str(log)
    )
    with server.host(path=str(link)) as host:
        assert query(host, "FREQ 47100;SYST:STEP 0.3;:SYST:TIME?") == "0.3"
    code = server.stop(sig)
    stderr = server.stderr_text()
    assert code == 0, f"{sig.name}: exit {code}\n{stderr}"
    assert not os.path.lexists(link) and not os.path.lexists(control), sig.name
    assert "usmdrive: stopped (" in stderr and " rows written" in stderr, stderr
    rows = _rows(log)
    assert [row[3] for row in rows if row[2] == "cmd"] == ["FREQ 47100;SYST:STEP 0.3;:SYST:TIME?"]
    assert rows[-1][2] == "meas" and rows[-1][1] == "0.300000", rows[-1]  # the final sample


def _reader(host: serial.Serial, into: list[bytes]) -> threading.Thread:
    """Read the port on a thread until it closes: replies the server writes just
    before it closes the port are read as they come (the pty drops what is unread)."""

    def read() -> None:
        while True:
            try:
                chunk = host.read(1)
                chunk += host.read(host.in_waiting)
            except (serial.SerialException, OSError, TypeError):
                return  # the server closed the port
            if chunk:
                into.append(chunk)

    thread = threading.Thread(target=read, daemon=True)
    thread.start()
    return thread


def test_a_step_cut_short_by_a_stop_pushes_an_error_before_later_replies(
    start_server, tmp_path
) -> None:
    scenario = write_busy_scenario(tmp_path / "busy.toml", 60.0)
    server = start_server("--clock", "virtual", "--scenario", str(scenario))
    received: list[bytes] = []
    with server.host(timeout=0.05) as host:
        host.write(b"*IDN?\n")
        reader = _reader(host, received)
        while not received:
            time.sleep(0.01)
        host.write(b"SYST:STEP 60;:SYST:TIME?;:SYST:ERR?\n")  # about 2 s of work
        time.sleep(0.2)
        server.proc.send_signal(signal.SIGTERM)
        assert server.proc.wait(timeout=20) == 0
        reader.join(timeout=5)
    replies = b"".join(received).decode("ascii").splitlines()[1:]
    # One line per reply or one ';'-joined line: either way two response units.
    units = [unit for line in replies for unit in line.split(";")]
    assert len(units) == 2, replies
    assert float(units[0]) < 60.0, units
    assert units[1] == '121,"Step cut short by shutdown"', units


def _unused_pty_number() -> int:
    taken = {int(name) for name in os.listdir("/dev/pts") if name.isdigit()}
    return max(taken, default=0) + 1000


def test_a_stale_link_to_a_vanished_pty_is_replaced(start_server, tmp_path) -> None:
    link = tmp_path / "usm"
    os.symlink(f"/dev/pts/{_unused_pty_number()}", link)
    server = start_server("--clock", "virtual", "--link", str(link))
    assert os.readlink(link) == server.port
    with server.host(path=str(link)) as host:
        assert query(host, "*IDN?").startswith("usmdrive,")
    assert server.stop() == 0
    assert "replacing the stale link" in server.stderr_text()
    assert not os.path.lexists(link)


def test_a_stale_link_to_a_pty_someone_else_now_holds_is_replaced(start_server, tmp_path) -> None:
    holder = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import os,sys,time; m,s=os.openpty(); print(os.ttyname(s));"
            "sys.stdout.flush(); time.sleep(60)",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        assert holder.stdout is not None
        reused = holder.stdout.readline().strip()
        link = tmp_path / "usm"
        os.symlink(reused, link)
        server = start_server("--clock", "virtual", "--link", str(link))
        assert os.readlink(link) == server.port != reused
        assert server.stop() == 0
    finally:
        holder.kill()
        holder.wait()


def test_a_link_a_live_server_serves_and_other_files_are_never_replaced(
    start_server, tmp_path
) -> None:
    live = start_server("--clock", "virtual")
    link = tmp_path / "usm"
    os.symlink(live.port, link)
    refused = serve_once(tmp_path, "--link", str(link))
    assert refused.returncode == 2, refused.stderr
    assert "already exists" in refused.stderr, refused.stderr
    assert os.readlink(link) == live.port
    plain = tmp_path / "plain"
    plain.write_text("keep\n")
    elsewhere = tmp_path / "elsewhere"
    os.symlink(str(plain), elsewhere)  # a symlink of ours, but not into /dev/pts
    refused = serve_once(tmp_path, "--control", str(elsewhere))
    assert refused.returncode == 2, refused.stderr
    assert plain.read_text() == "keep\n" and os.readlink(elsewhere) == str(plain)
    with live.host() as host:
        assert query(host, "*IDN?").startswith("usmdrive,")


class _StoppingAfter:
    """A stand-in for the host port's server whose stop flag rises after ``polls``."""

    def __init__(self, polls: int) -> None:
        self._polls = polls

    @property
    def stopping(self) -> bool:
        self._polls -= 1
        return self._polls < 0


def test_the_cut_short_error_is_queued_before_the_next_command_runs() -> None:
    from usmdrive import params
    from usmdrive.commands.serve_cmd import STEP_CUT_SHORT, _stop_steps_with
    from usmdrive.protocol import Interpreter
    from usmdrive.sim import ClockKind, Engine

    engine = Engine(params.load(None), ClockKind.VIRTUAL)
    interpreter = Interpreter(engine.firmware)
    _stop_steps_with(engine, _StoppingAfter(polls=5), interpreter)  # type: ignore[arg-type]
    replies = interpreter.feed(b"SYST:STEP 60;:SYST:TIME?;:SYST:ERR?;:SYST:ERR?\n")
    units = [u for line in replies.decode("ascii").splitlines() for u in line.split(";")]
    assert len(units) == 3, units
    assert 0.0 < float(units[0]) < 60.0, units
    assert units[1] == f'{STEP_CUT_SHORT},"Step cut short by shutdown"'
    assert units[2] == '0,"No error"'  # pushed once, however often the engine asks
