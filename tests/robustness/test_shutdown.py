"""SIGTERM in the middle of a soft start (real clock): a clean exit and a complete log."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import time

from tests.robustness.serve_process import errors, query
from usmdrive.telemetry import COLUMNS


def test_sigterm_during_a_soft_start_ramp_exits_0_with_a_complete_log(
        start_server, tmp_path) -> None:
    log, link = tmp_path / "telemetry.csv", tmp_path / "usm"
    server = start_server("--clock", "real", "--log", str(log), "--link", str(link))
    assert os.readlink(link) == server.port
    with server.host() as host:
        assert query(host, "SYST:POW?") in ("1", "0")
        host.write(b"SYST:POW ON;:OUTP:RAMP 5;:OUTP ON\n")
        time.sleep(0.5)
        amplitude = float(query(host, "MEAS:VOLT?"))
        assert errors(host) == [0]
        # Mid-ramp: some voltage, well short of the 300 Vpp target.
        assert 0.0 < amplitude < 250.0, amplitude
        before = server.footprint()
        code = server.stop()
    stderr = server.stderr_text()
    assert code == 0, stderr
    assert not os.path.lexists(link), "the link outlived the server"
    text = log.read_bytes()
    assert text.endswith(b"\r\n"), f"partial last line: {text[-80:]!r}"
    rows = list(csv.reader(text.decode("ascii").splitlines()))
    assert tuple(rows[0]) == COLUMNS
    assert all(len(row) == len(COLUMNS) for row in rows), "a row of the wrong width"
    events = [row[2] for row in rows[1:]]
    assert "cmd" in events and "meas" in events
    last = dict(zip(COLUMNS, rows[-1], strict=True))
    assert last["event"] == "meas", rows[-1]  # the final sample written on the way out
    assert float(last["sim_s"]) > 0.0, last  # a loaded machine lags the wall clock
    assert 0.0 < float(last["output_vpp"]) < 300.0, last  # stopped mid-ramp
    assert "stopped" in stderr, f"{stderr} (server before SIGTERM: {before})"


def test_sigterm_is_served_promptly_even_while_long_steps_are_queued(start_server) -> None:
    server = start_server("--clock", "virtual")
    with server.host() as host:
        query(host, "*IDN?")
        host.write(b"SYST:STEP 60;STEP 60;STEP 60;STEP 60;STEP 60\n")  # minutes of work
        time.sleep(0.5)
        server.proc.send_signal(signal.SIGTERM)
        try:
            code = server.proc.wait(timeout=3)
        except subprocess.TimeoutExpired:
            code = None
            server.proc.kill()  # not worth waiting minutes for
            server.proc.wait()
    assert code == 0, "still running 3 s after SIGTERM"
