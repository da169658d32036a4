"""Tracking benchmark: ten simulated minutes of closed-loop speed tracking.

A virtual-clock emulator in a subprocess, cold start at 0.2 N·m, the reference speed
tracker holding 23 rpm through the pty while the motor warms by about 20 K; the wall
time of the ten minutes, and the tracker's figures: the lock time (the first sample
within 2 % of the set point) and the worst speed error of any sample after it.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path

from usmdrive.control import SpeedTracker
from usmdrive.host import DriveClient
from usmdrive.host.served import start_served, stop_process
from usmdrive.params import Params
from usmdrive.sim.scenario import write_scenario

DURATION_S = 600.0
PERIOD_S = 0.1
TARGET_RPM = 23.0


def run(params: Params, params_file: str | None) -> dict[str, object]:
    """``tracking_wall_s`` (wall seconds of the ten simulated minutes) and the run's metrics."""
    with tempfile.TemporaryDirectory() as tmp:
        scenario = write_scenario(
            Path(tmp) / "cold.toml", load=[(0.0, 0.2)], initial_temp_c=params.bench.ambient_temp_c
        )
        cmd = [
            sys.executable,
            "-m",
            "usmdrive",
            "serve",
            "--clock",
            "virtual",
            "--scenario",
            str(scenario),
        ]
        if params_file:
            cmd += ["--params", params_file]
        proc, port = start_served(cmd)
        try:
            with DriveClient(port, timeout=60.0) as drive:
                drive.require_clock(virtual=True)
                drive.set_output(True)
                drive.step(0.3)
                start = time.perf_counter()
                tracker = SpeedTracker(
                    drive,
                    c0_f=params.plant.stator.clamped_capacitance_f,
                    target_rpm=TARGET_RPM,
                    period_s=PERIOD_S,
                )
                result = tracker.run(DURATION_S)
                wall = time.perf_counter() - start
                temp = drive.measure_temperature()
        finally:
            stop_process(proc, 20.0)
    return {
        "tracking_wall_s": wall,
        "tracking_lock_time_s": result.lock_time_s,
        "tracking_speed_error_pct_max": result.speed_error_pct_max,
        "tracking_freq_final_hz": result.freq_final_hz,
        "tracking_pulled_out": result.pulled_out,
        "tracking_stator_temp_c": temp,
    }
