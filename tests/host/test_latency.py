"""bench_latency returns sane keys against a drive double (no speed asserted)."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive.errors import UsageError
from usmdrive.host import bench_latency
from usmdrive.host.latency import percentile


def test_bench_latency_reports_percentiles_and_rates(drive_on_pty) -> None:
    path, double = drive_on_pty({"*IDN?": "ACME,USM,1,2", "MEAS:SPE?": "0"})
    result = bench_latency(path, 20)
    assert set(result) >= {
        "n",
        "idn_p50_ms",
        "idn_p99_ms",
        "speed_p50_ms",
        "speed_p99_ms",
        "commands_per_s",
        "sequential_per_s",
    }
    assert result["n"] == 20
    for key in ("idn", "speed"):
        assert 0 < result[f"{key}_p50_ms"] <= result[f"{key}_p99_ms"]
    assert result["commands_per_s"] > 0
    assert result["sequential_per_s"] > 0
    assert double.commands.count("*IDN?") == 20
    assert double.commands.count("MEAS:SPE?") == 40  # sequential, then pipelined
    assert "SYST:ERR?" not in double.commands  # round trips are measured unchecked


def test_bench_latency_refuses_empty_runs() -> None:
    with pytest.raises(UsageError):
        bench_latency("loop://", 0)


@pytest.mark.parametrize("q", [0, 1, 37.5, 50, 99, 100])
@pytest.mark.parametrize("count", [1, 2, 7, 200])
def test_percentile_matches_numpys_linear_definition(q: float, count: int) -> None:
    rng = np.random.default_rng(20261214)
    values = list(rng.exponential(1.0, size=count))
    assert_allclose(percentile(values, q), np.percentile(values, q), rtol=1e-12)


def test_host_side_starts_no_thread_a_signal_could_land_on() -> None:
    # Ctrl-C at the prompt must reach the main thread: importing the host command
    # must not start a thread pool (numpy's BLAS would).
    probe = (
        "import os, usmdrive.commands.host_cmd, usmdrive.host; "
        "print(len(os.listdir('/proc/self/task')))"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "1"
