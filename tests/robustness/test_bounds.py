"""Per-connection resource bounds (the table in docs/security.md), each checked."""

from __future__ import annotations

import csv

import pytest

from tests.robustness.serve_process import errors, query
from usmdrive.telemetry import COLUMNS, TelemetryLog
from usmdrive.transport.pty_server import DEFAULT_OUTPUT_LIMIT

RSS_SLACK_KIB = 4096


def test_input_line_past_256_bytes_is_one_overrun_and_costs_no_memory(shared_server) -> None:
    with shared_server.host() as host:
        host.write(b"*CLS\n")
        query(host, "*IDN?")
        before = shared_server.baseline_footprint()
        host.write(b"A" * 4_000_000 + b"\n")  # one 4 MB line
        assert errors(host) == [-363]
        host.write(b"*ESE 1" + b" " * 250 + b"\n")  # 256 bytes: still a line
        assert query(host, "*ESE?") == "1"
        after = shared_server.settled_footprint(before.fds)
    assert after.rss_kib - before.rss_kib < RSS_SLACK_KIB, f"before {before}, after {after}"


def test_error_queue_holds_16_then_overflow(shared_server) -> None:
    with shared_server.host() as host:
        host.write(b"*CLS\n")
        for _ in range(1000):
            host.write(b"NOSUCH\n")
        assert query(host, "SYST:ERR:COUN?") == "16"
        queued = errors(host)
        assert queued == [-113] * 15 + [-350]


def test_output_for_a_host_that_never_reads_stays_bounded(shared_server) -> None:
    queries = 40_000  # about 1.5 MB of replies, never read while they are sent
    with shared_server.host(timeout=2) as host:
        query(host, "*IDN?")
        before = shared_server.baseline_footprint()
        reply = query(host, "*IDN?").encode() + b"\n"
        for _ in range(queries // 1000):
            host.write(b"*IDN?\n" * 1000)
        host.write(b"*ESE 99;*ESE?\n")
        received = bytearray()
        while not received.endswith(b"99\n"):
            chunk = host.read(65536)
            assert chunk, f"reply stream stopped after {len(received)} bytes"
            received += chunk
        after = shared_server.settled_footprint(before.fds)
    lines = bytes(received).split(b"\n")[:-2]
    figures = f"{len(received)} bytes read of {queries * len(reply)}; before {before}, " \
              f"after {after}"
    assert set(lines) == {reply[:-1]}, "a spliced reply line"  # whole lines only
    # The queue held at most output_limit; the pty itself holds a little more.
    assert len(received) <= DEFAULT_OUTPUT_LIMIT + 256 * 1024, figures
    assert len(lines) < queries, figures
    assert after.rss_kib - before.rss_kib < RSS_SLACK_KIB, figures


class FakeClock:
    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def test_telemetry_rows_are_bounded_whatever_the_host_sends(tmp_path) -> None:
    clock = FakeClock()
    log = TelemetryLog(tmp_path / "t.csv", rows_per_s=100.0, row_burst=50, clock=clock)
    for i in range(10_000):  # a flood inside one instant
        log.command(0.0, f"*IDN? {i}")
    assert log.rows == 50
    assert log.skipped == 10_000 - 50
    clock.now += 10.0  # ten seconds later: 50 rows of budget again (the burst caps it)
    for i in range(10_000):
        log.command(1.0, "LOAD:TORQ 0.1")
        log.sample(1.0 + i, (1.0,) * 7)
    log.sample(2e4, (2.0,) * 7, force=True)  # the final sample always goes in
    log.close()
    rows = list(csv.reader((tmp_path / "t.csv").read_text().splitlines()))
    assert tuple(rows[0]) == COLUMNS
    body = rows[1:]
    assert len(body) == log.rows == 50 + 50 + 1 + 1
    skipped = [row for row in body if row[2] == "skipped"]
    assert len(skipped) == 2
    assert sum(int(row[3].split()[0]) for row in skipped) == log.skipped
    assert body[-1][2] == "meas" and body[-1][1] == "20000.000000"


def test_telemetry_rate_limit_is_a_sustained_rate(tmp_path) -> None:
    clock = FakeClock()
    log = TelemetryLog(tmp_path / "t.csv", rows_per_s=500.0, row_burst=2000, clock=clock)
    for _ in range(100_000):  # 100 000 lines over 10 s: 10 000 per second offered
        clock.now += 1e-4
        log.command(0.0, "X")
    log.close()
    # At most the burst plus the rate times the span (and a skipped row per refill).
    assert log.rows <= 2000 + 500 * 10 + 1
    assert log.rows == pytest.approx(2000 + 500 * 10, rel=0.05)  # the budget is used
