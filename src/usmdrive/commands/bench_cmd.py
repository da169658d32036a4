"""``usmdrive bench``: speed and accuracy figures as one JSON object on stdout."""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence

from usmdrive import jit, params
from usmdrive.errors import UsageError, UsmdriveError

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


#: the figures measured again with ``USMDRIVE_JIT=0`` (the plain-Python references),
#: reported beside the compiled run's as ``<key>_reference``
HEADLINE = (
    "plant_rtf",
    "switch_rtf",
    "chain_rtf",
    "latency_p50_ms",
    "latency_p99_ms",
    "commands_per_s",
    "serve_start_s",
    "tracking_wall_s",
    "grid1000_points_per_s",
)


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
    parser.add_argument(
        "--no-reference",
        action="store_true",
        help="skip the second run of each section with USMDRIVE_JIT=0 (the *_reference keys)",
    )


def reference_figures(name: str, params_file: str | None) -> dict[str, object]:
    """Section ``name`` run again in a child process with ``USMDRIVE_JIT=0``.

    A child, because the switch is read once at import: this process has compiled
    kernels loaded. Returns the headline figures it measured as ``<key>_reference``.
    """
    argv: Sequence[str] = [sys.executable, "-m", "usmdrive", "bench", "--only", name,
                           "--quiet", "--no-reference"]
    if params_file is not None:
        argv = [*argv, "--params", params_file]
    child = subprocess.run(argv, env={**os.environ, jit.ENV: "0"}, capture_output=True,
                           text=True, check=False)
    if child.returncode != 0:
        last = (child.stderr.strip().splitlines() or ["no message"])[-1]
        raise UsmdriveError(f"the reference run of bench section {name} failed: {last}")
    figures = json.loads(child.stdout)
    return {f"{key}_reference": figures[key] for key in HEADLINE if key in figures}


def run(args: argparse.Namespace) -> int:
    p = params.load(args.params)
    names = args.only or [s for s in SECTIONS if s in AVAILABLE]
    missing = [n for n in names if n not in AVAILABLE]
    if missing:
        raise UsageError(f"bench section(s) not available in this version: {', '.join(missing)}")
    with_reference = jit.enabled() and not args.no_reference
    out: dict[str, object] = {"cpu_count": os.cpu_count(), "jit": jit.enabled()}
    if jit.enabled():
        # compile (or load) every kernel before any section times anything
        out["jit_compile_s"] = jit.compile_kernels(every=True)
    for k, name in enumerate(names, start=1):
        # progress on stderr: stdout holds the JSON object alone
        _progress(args.quiet, f"[{k}/{len(names)}] {name}: {PURPOSE[name]} ...")
        started = time.monotonic()
        out.update(AVAILABLE[name](p, args.params))
        _progress(args.quiet, f"[{k}/{len(names)}] {name}: done in "
                              f"{time.monotonic() - started:.1f} s")
        if with_reference:
            _progress(args.quiet, f"[{k}/{len(names)}] {name}: again with {jit.ENV}=0 ...")
            started = time.monotonic()
            out.update(reference_figures(name, args.params))
            _progress(args.quiet, f"[{k}/{len(names)}] {name}: reference done in "
                                  f"{time.monotonic() - started:.1f} s")
    json.dump(out, sys.stdout)
    sys.stdout.write("\n")
    return 0


def _progress(quiet: bool, line: str) -> None:
    if not quiet:
        sys.stderr.write(f"usmdrive bench: {line}\n")
        sys.stderr.flush()
