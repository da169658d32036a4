#!/usr/bin/env python3
"""Round trips of a server with no engine thread, alone and beside a running engine.

Answers whether an engine in a process of its own would take the real clock's tail
off the reply path. The measured server is the emulator with the virtual clock (no
engine thread, so nothing shares its interpreter); beside it, in another process,
runs a real-clock emulator with its output on and a brake (its engine ticks every
control period, as the serving emulator's own would). The two alternate ``--rounds``
times; each line is one measurement, ms, as ``usmdrive bench --only latency`` takes it
(the worse of ``*IDN?`` and ``MEAS:SPE?``); the real-clock emulator itself is
measured too, after the server beside it. If the tail beside the engine is the real
clock's (docs/performance.md), the engine's share is the machine's cores, not the
interpreter: a separate process keeps it.

``--pin`` puts this process, the client, and the servers it starts on the first
processor it may use and every thread of the engine beside on the second: the engine
then never takes the processor the reply path runs on (Linux; two processors needed).

Usage::

    python tools/latency_beside_engine.py [--rounds 3] [--n 2000] [--pin]
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import time

from usmdrive.benchmarks.latency import STOP_S, headline, served_latency
from usmdrive.host.client import DriveClient
from usmdrive.host.latency import bench_latency
from usmdrive.host.served import start_served, stop_process

#: the engine beside the measured server: output on against this brake, N*m
BRAKE_NM = 0.1
#: wall time the engine beside runs before the measurement, s (past its soft start)
RUN_IN_S = 2.0


def engine_beside() -> tuple[subprocess.Popen[str], str]:
    """A real-clock emulator in its own process, output on, past its soft start, and
    its port."""
    proc, port = start_served([sys.executable, "-m", "usmdrive", "serve", "--clock", "real"])
    try:
        with DriveClient(port, timeout=5.0) as drive:
            drive.write(f"LOAD:TORQ {BRAKE_NM};:OUTP ON")
        time.sleep(RUN_IN_S)
    except BaseException:
        stop_process(proc, STOP_S)  # not left running behind a failed start or a Ctrl-C
        raise
    return proc, port


def pin_process(pid: int, cpus: set[int]) -> None:
    """Restrict every thread of a process to some processors (Linux).

    Parameters
    ----------
    pid : int
        The process; threads it starts later inherit the setting from theirs.
    cpus : set of int
        The processors it may run on.
    """
    for tid in os.listdir(f"/proc/{pid}/task"):
        with contextlib.suppress(ProcessLookupError):  # a thread that ended meanwhile
            os.sched_setaffinity(int(tid), cpus)


def main(argv: list[str] | None = None) -> int:
    """Print one line per measurement; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=3, help="alternations (default 3)")
    parser.add_argument("--n", type=int, default=2000, help="round trips per query")
    parser.add_argument(
        "--pin", action="store_true",
        help="the client and the measured server on one processor, the engine on another",
    )
    args = parser.parse_args(argv)
    if args.rounds < 1 or args.n < 10:
        parser.error("--rounds must be at least 1 and --n at least 10")
    cpus = sorted(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else []
    if args.pin:
        if len(cpus) < 2:
            parser.error("--pin needs two processors this process may run on")
        os.sched_setaffinity(0, {cpus[0]})  # the servers started from here inherit it
    virtual = [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"]
    print("case                      p50_ms  p99_ms  commands_per_s")
    for _ in range(args.rounds):
        alone = served_latency(virtual, args.n)
        beside, port = engine_beside()
        try:
            if args.pin:
                pin_process(beside.pid, {cpus[1]})
            with_engine = served_latency(virtual, args.n)
            real = headline(bench_latency(port, args.n))
        finally:
            stop_process(beside, STOP_S)
        for name, fig in (("virtual alone", alone), ("virtual beside an engine", with_engine),
                          ("real clock (the engine)", real)):
            print(f"{name:25s} {fig['p50']:7.3f} {fig['p99']:7.3f} {fig['commands_per_s']:9.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
