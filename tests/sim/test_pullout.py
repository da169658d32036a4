"""Pull-out: a loaded motor swept below resonance stalls and restarts only higher up."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from usmdrive.sweep import parse_values


def test_ranges_chain_down_and_back_up() -> None:
    assert parse_values("47300:47100:-100,47200:47300:100", "freq") == [
        47300.0, 47200.0, 47100.0, 47200.0, 47300.0]


def test_sweep_down_then_up_shows_the_pull_out_hysteresis() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "usmdrive", "sweep", "freq", "--mode", "STAT", "--torque", "0.5",
         "--freq", "47300:45900:-100,46000:47300:100", "--format", "json"],
        capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)["rows"]
    turn = 1 + min(range(len(rows)), key=lambda i: rows[i]["freq_hz"])
    down, up = rows[:turn], rows[turn:]
    stall_down = max(r["freq_hz"] for r in down if r["speed_rpm"] == 0.0)
    restart_up = min(r["freq_hz"] for r in up if r["speed_rpm"] > 0.0)
    # stalled going down (at 46.2 kHz with the published set); going up it stays
    # stalled past that (200 Hz with the published set's breakaway friction)
    assert restart_up - stall_down >= 150.0
    speed = {r["freq_hz"]: r["speed_rpm"] for r in down}
    for r in up:
        if r["freq_hz"] <= stall_down:
            assert r["speed_rpm"] == 0.0
        elif r["freq_hz"] < restart_up:  # the hysteresis: turned going down, not going up
            assert r["speed_rpm"] == 0.0 and speed[r["freq_hz"]] > 0.0
        else:
            assert r["speed_rpm"] == pytest.approx(speed[r["freq_hz"]], rel=0.02)
