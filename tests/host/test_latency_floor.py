"""The latency benchmark's floor: a pty server that answers every line at once."""

from __future__ import annotations

import subprocess
import sys

from usmdrive.host.latency import bench_latency


def test_the_floor_server_answers_every_query_of_the_latency_client() -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive.benchmarks.pty_echo"],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stdout is not None
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/")
        figures = bench_latency(port, 20, timeout=5.0)
        assert 0.0 < float(figures["idn_p50_ms"]) <= float(figures["idn_p99_ms"])
        assert float(figures["commands_per_s"]) > 0.0
    finally:
        proc.stdin.close()  # its end of stdin closing ends the server
        assert proc.wait(timeout=10) == 0
