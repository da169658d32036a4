"""``usmdrive bench``: speed and accuracy figures as one JSON object on stdout."""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable

from usmdrive import params
from usmdrive.errors import UsageError

HELP = "benchmark the models; prints one JSON object"

SECTIONS = ("plant", "switch", "chain", "latency", "tracking", "sweep")


def _plant(p: params.Params) -> dict[str, float]:
    from usmdrive.benchmarks import plant

    return plant.run(p.plant)


def _latency(p: params.Params, params_file: str | None) -> dict[str, float]:
    from usmdrive.benchmarks import latency

    return latency.run(params_file)


def _switch(p: params.Params, _: str | None) -> dict[str, float]:
    from usmdrive.benchmarks import switch
    from usmdrive.power import bench
    from usmdrive.sim.fidelity import engine_soft_start

    fid = bench.fidelity_errors(p)
    # the two engines, each with its own feed-forward, through the default soft start
    starts = [engine_soft_start(p, mode) for mode in ("STAT", "DUAL")]
    return {
        "switch_rtf": float(bench.switch_rtf()["rtf"]),
        "fidelity_amp_err_pct": float(fid["amp_err_pct"]),
        "fidelity_phase_err_deg": float(fid["phase_err_deg"]),
        "fidelity_bus_err_pct": float(fid["bus_err_pct"]),
        "fidelity_soft_start_pct_fs": max(s["ramp_pct_of_full_scale"] for s in starts),
        "fidelity_after_start_pct_fs": max(s["after_pct_of_full_scale"] for s in starts),
        **switch.run(p),
    }


def _chain(p: params.Params, _: str | None) -> dict[str, float]:
    from usmdrive.benchmarks import chain

    return chain.run(p)


def _tracking(p: params.Params, params_file: str | None) -> dict[str, float]:
    from usmdrive.benchmarks import tracking

    return tracking.run(p, params_file)  # type: ignore[return-value]


def _sweep(p: params.Params, _: str | None) -> dict[str, float]:
    from usmdrive.benchmarks import grid

    return grid.run(p)  # type: ignore[return-value]


#: section name -> benchmark; sections of later milestones are absent until they exist
AVAILABLE: dict[str, Callable[[params.Params, str | None], dict[str, float]]] = {
    "plant": lambda p, _: _plant(p),
    "latency": _latency,
    "switch": _switch,
    "chain": _chain,
    "tracking": _tracking,
    "sweep": _sweep,
}


#: what each section does (its progress line)
PURPOSE = {
    "plant": "plant integrator against the Radau reference",
    "switch": "switch-exact chain speed and fidelity",
    "chain": "the whole engine (envelope chain and plant) against the wall clock",
    "latency": "2000 commands through a real-clock server's pty",
    "tracking": "10 simulated minutes of a reference tracker on a served drive",
    "sweep": "a 1000-point grid, in-process, on a pool and on dask",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--only",
        nargs="+",
        choices=SECTIONS,
        metavar="NAME",
        help=f"sections to run ({'|'.join(SECTIONS)}); default all available",
    )
    parser.add_argument(
        "--json",
        action="store_true",
        help="accepted for compatibility: the output is always one JSON object",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")


def run(args: argparse.Namespace) -> int:
    p = params.load(args.params)
    names = args.only or [s for s in SECTIONS if s in AVAILABLE]
    missing = [n for n in names if n not in AVAILABLE]
    if missing:
        raise UsageError(f"bench section(s) not available in this version: {', '.join(missing)}")
    out: dict[str, object] = {"cpu_count": os.cpu_count()}
    for k, name in enumerate(names, start=1):
        # progress on stderr: stdout holds the JSON object alone
        if not args.quiet:
            sys.stderr.write(f"usmdrive bench: [{k}/{len(names)}] {name}: {PURPOSE[name]} ...\n")
            sys.stderr.flush()
        started = time.monotonic()
        out.update(AVAILABLE[name](p, args.params))
        if not args.quiet:
            sys.stderr.write(
                f"usmdrive bench: [{k}/{len(names)}] {name}: done in "
                f"{time.monotonic() - started:.1f} s\n"
            )
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0
