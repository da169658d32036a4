"""Latency benchmark: round trips over the pty while the plant runs in real time.

Starts ``usmdrive serve --clock real`` in a subprocess, switches the output on (the
motor runs, the engine steps every control period), and measures ``*IDN?`` and
``MEAS:SPE?`` round trips and the sustained command rate with a pyserial host, then
reads the server's overrun count and how far simulated time drifted from wall time.
``serve_start_s`` is the wall time from starting the server to its port line (warm:
the bench has loaded the kernels into numba's cache before any section runs).

The same client then measures, in the same run and with nothing else running, the
emulator with the virtual clock (no engine thread: ``latency_virtual_*``) and the
machine's floor, a server that answers every line at once
(:mod:`usmdrive.benchmarks.pty_echo`, ``latency_floor_*``): virtual minus floor is the
reply path's own cost, real minus virtual the engine thread's.
"""

from __future__ import annotations

import subprocess
import sys
import time

from usmdrive.host import DriveClient
from usmdrive.host.latency import bench_latency
from usmdrive.host.served import start_served, stop_process

#: wall time over which simulated time is compared with the wall clock, s
TRACKING_S = 10.0
#: how long a server has to end at SIGTERM before it is killed, s
STOP_S = 20.0


def run(params_file: str | None, n: int = 2000) -> dict[str, float]:
    """``latency_p50_ms``, ``latency_p99_ms``, ``commands_per_s``, ``serve_start_s``,
    clock figures, and the same round trips with the virtual clock and the floor."""
    cmd = [sys.executable, "-m", "usmdrive", "serve", "--clock", "real"]
    if params_file:
        cmd += ["--params", params_file]
    started = time.perf_counter()
    proc, port = start_served(cmd)
    serve_start_s = time.perf_counter() - started
    try:
        with DriveClient(port, timeout=5.0) as drive:
            drive.write("LOAD:TORQ 0.1;:OUTP ON")
            time.sleep(2.0)  # past the soft start: the plant runs in steady state
            wall0, sim0 = time.monotonic(), drive.time()
            overruns0 = drive.overruns()
        figures = bench_latency(port, n)
        # Track simulated against wall time over at least TRACKING_S with the output on.
        time.sleep(max(0.0, TRACKING_S - (time.monotonic() - wall0)))
        with DriveClient(port, timeout=5.0) as drive:
            wall1, sim1 = time.monotonic(), drive.time()
            overruns = drive.overruns()
            drive.write("OUTP OFF")
        worst = headline(figures)
        result = {
            "latency_p50_ms": worst["p50"],
            "latency_p99_ms": worst["p99"],
            "idn_p99_ms": float(figures["idn_p99_ms"]),
            "speed_p99_ms": float(figures["speed_p99_ms"]),
            "commands_per_s": worst["commands_per_s"],
            "serve_start_s": serve_start_s,
            "real_clock_tracking_pct": 100.0 * ((sim1 - sim0) / (wall1 - wall0) - 1.0),
            "real_clock_tracking_window_s": wall1 - wall0,
            "real_clock_overruns": overruns,
            "real_clock_overruns_in_window": overruns - overruns0,
        }
    finally:
        stop_process(proc, STOP_S)
    # measured once the emulator has stopped: its engine would load the machine
    virtual = ["-m", "usmdrive", "serve", "--clock", "virtual"]
    if params_file:
        virtual += ["--params", params_file]
    for name, server in (("virtual", virtual), ("floor", ["-m", "usmdrive.benchmarks.pty_echo"])):
        figures = served_latency([sys.executable, *server], n)
        result[f"latency_{name}_p50_ms"] = figures["p50"]
        result[f"latency_{name}_p99_ms"] = figures["p99"]
        result[f"commands_per_s_{name}"] = figures["commands_per_s"]
    return result


def served_latency(cmd: list[str], n: int) -> dict[str, float]:
    """Round trips of the same client against a server with no engine thread beside it.

    Parameters
    ----------
    cmd : list of str
        Starts the server, which prints its port on stdout and ends when stdin closes
        (or at SIGTERM).
    n : int
        Round trips per measured query.

    Returns
    -------
    dict
        As :func:`headline`.
    """
    proc, port = start_served(cmd, stdin=subprocess.PIPE)
    try:
        figures = bench_latency(port, n)
    finally:
        stop_process(proc, STOP_S)
    return headline(figures)


def headline(figures: dict[str, float | int | str]) -> dict[str, float]:
    """``p50`` and ``p99`` (ms, the worse of ``*IDN?`` and ``MEAS:SPE?``) and
    ``commands_per_s`` of :func:`~usmdrive.host.latency.bench_latency`'s figures."""
    return {
        "p50": max(float(figures["idn_p50_ms"]), float(figures["speed_p50_ms"])),
        "p99": max(float(figures["idn_p99_ms"]), float(figures["speed_p99_ms"])),
        "commands_per_s": float(figures["commands_per_s"]),
    }
