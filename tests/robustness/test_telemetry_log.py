"""The ``--log`` file against a live server: write errors, flushing, failed starts,
permissions and spreadsheet formulas (issues 14.3, 14.10-14.12, 13.11)."""

from __future__ import annotations

import csv
import os
import resource
import signal
import stat
import time
from pathlib import Path

from tests.robustness.serve_process import errors, query, serve_once
from tests.robustness.test_bounds import FakeClock
from usmdrive.telemetry import COLUMNS, TelemetryLog

#: file size limit of the full-disk test, bytes (150 host lines log about 19 KiB)
FSIZE_LIMIT = 12 * 1024


def _rows(path: Path) -> list[list[str]]:
    """The log read with the csv module; it must be whole rows of the right width."""
    data = path.read_bytes()
    assert data == b"" or data.endswith(b"\r\n"), f"partial last row: {data[-60:]!r}"
    with open(path, newline="", encoding="ascii") as handle:
        rows = list(csv.reader(handle))
    assert not rows or tuple(rows[0]) == COLUMNS
    assert all(len(row) == len(COLUMNS) for row in rows), "a row of the wrong width"
    return rows[1:]


def _limit_file_size() -> None:
    """In the child: the log's filesystem is "full" past FSIZE_LIMIT bytes."""
    os.environ["PYTHONDONTWRITEBYTECODE"] = "1"  # only the log meets the limit
    _, hard = resource.getrlimit(resource.RLIMIT_FSIZE)
    resource.setrlimit(resource.RLIMIT_FSIZE, (FSIZE_LIMIT, hard))


def test_a_full_log_stops_the_log_not_the_drive(start_server, tmp_path) -> None:
    log = tmp_path / "telemetry.csv"
    server = start_server("--clock", "virtual", "--log", str(log), preexec_fn=_limit_file_size)
    with server.host(timeout=20) as host:
        for index in range(150):  # past the limit
            assert query(host, f"*OPC?;:SYST:STEP 0.1;:FREQ {47000 + index}") == "1"
        assert query(host, "*IDN?").startswith("usmdrive,")
        time.sleep(1.0)  # the rows reach the file within a flush period (0.5 s)
        codes = errors(host)
        assert codes == [120], codes  # the log's failure, once
        assert query(host, "SYST:STEP 1;:SYST:TIME?") == "16.0"  # still serving
    code = server.stop()
    stderr = server.stderr_text()
    assert code == 0, stderr
    assert stderr.count("the log stops here") == 1, stderr
    assert "File too large" in stderr, stderr
    assert "not written after the write failed" in stderr, stderr
    rows = _rows(log)
    assert 100 < len(rows) < 150 * 2, len(rows)
    assert log.stat().st_size <= FSIZE_LIMIT
    written = int(stderr.split(" rows written")[0].rsplit(" ", 1)[1])
    assert written == len(rows), stderr


def test_an_idle_virtual_clock_log_is_on_disk_before_a_kill(start_server, tmp_path) -> None:
    log = tmp_path / "telemetry.csv"
    server = start_server("--clock", "virtual", "--log", str(log))
    with server.host() as host:
        for index in range(50):
            assert query(host, f"FREQ {47000 + index};*OPC?") == "1"
        assert query(host, "SYST:STEP 2;:SYST:TIME?") == "2.0"
        time.sleep(1.5)  # idle: three flush periods of 0.5 s
        server.proc.send_signal(signal.SIGKILL)
        server.proc.wait(timeout=10)
    rows = _rows(log)
    commands = [row for row in rows if row[2] == "cmd"]
    samples = [row for row in rows if row[2] == "meas"]
    assert len(commands) == 51, len(commands)
    assert samples and float(samples[-1][1]) == 2.0, samples[-1:]


def test_a_failed_start_leaves_no_log_and_the_rerun_starts(start_server, tmp_path) -> None:
    log, taken = tmp_path / "telemetry.csv", tmp_path / "taken"
    taken.write_text("someone's file\n")
    for option in ("--control", "--link"):
        failed = serve_once(tmp_path, "--log", str(log), option, str(taken))
        assert failed.returncode == 2, failed.stderr
        assert "already exists" in failed.stderr, failed.stderr
        assert not os.path.lexists(log), f"{option}: a failed start left the log behind"
    assert taken.read_text() == "someone's file\n"
    server = start_server(
        "--clock", "virtual", "--log", str(log), "--control", str(tmp_path / "control")
    )
    with server.host() as host:
        assert query(host, "*IDN?").startswith("usmdrive,")
    assert server.stop() == 0
    assert [row[3] for row in _rows(log) if row[2] == "cmd"] == ["*IDN?"]


def test_the_log_is_owner_only_and_host_formulas_stay_text(start_server, tmp_path) -> None:
    log = tmp_path / "telemetry.csv"
    os.umask(old := os.umask(0))  # the test's own umask, put back at once
    server = start_server("--clock", "virtual", "--log", str(log))
    hostile = [
        '=HYPERLINK("http://example.invalid/","click")',
        "+1+1",
        "-2+3",
        "@SUM(1)",
        "\t=1+2",
        "  =1+2",
        "FREQ 47000",
    ]
    with server.host() as host:
        for line in hostile:
            host.write(line.encode("ascii") + b"\n")
        assert query(host, "SYST:STEP 2;*OPC?") == "1"
    assert server.stop() == 0
    assert stat.S_IMODE(log.stat().st_mode) == 0o600, (oct(log.stat().st_mode), oct(old))
    rows = _rows(log)
    details = [row[3] for row in rows if row[2] == "cmd"]
    assert details[: len(hostile)] == [
        "'" + line if line.lstrip(" ")[0] in "=+-@\t" else line for line in hostile
    ]
    numbers = [cell for row in rows if row[2] == "meas" for cell in row[4:]]
    values = [float(cell) for cell in numbers]  # every measurement cell is a number
    assert any(value < 0 for value in values), "no negative reading to check"
    assert not any(cell.startswith("'") for cell in numbers)


def test_a_sustained_flood_gives_one_skipped_row_per_gap(tmp_path) -> None:
    clock = FakeClock()
    path = tmp_path / "t.csv"
    log = TelemetryLog(path, rows_per_s=500.0, row_burst=2000, clock=clock)
    offered = 50_000
    for index in range(offered):  # 10 000 lines per second for 5 s
        clock.now += 1e-4
        log.command(0.0, f"X {index}")
    log.close()
    rows = _rows(path)
    # Walk the log: every gap in the numbering is announced by exactly one skipped row
    # right before the first row after it, carrying the gap's length.
    expected, gaps, announced = 0, 0, None
    for row in rows:
        if row[2] == "skipped":
            assert announced is None, "two skipped rows in a row"
            announced = int(row[3].split()[0])
            continue
        index = int(row[3].split()[1])
        if index != expected:
            gaps += 1
            assert announced == index - expected, (row, announced, expected)
        else:
            assert announced is None, f"a skipped row without a gap before {row}"
        announced, expected = None, index + 1
    assert announced == offered - expected  # close() announces the last gap
    skipped_rows = sum(row[2] == "skipped" for row in rows)
    assert skipped_rows == gaps + 1
    # The budget still shapes the rate: the burst, then 500 rows/s (a gap per second).
    assert skipped_rows <= 6, skipped_rows
    assert log.skipped == offered - (len(rows) - skipped_rows)
