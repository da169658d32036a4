"""``usmdrive sweep load|freq|phase|grid``: steady running over settings, tables, CSV, plots.

``load``, ``freq`` and ``phase`` move one motor through one swept setting, as on the
bench, and print a table or JSON. ``grid`` runs every point of a product of axes (drive
settings and ``--param`` parameters) from rest, in-process or on a process pool or
dask, streaming rows to ``--out FILE.csv`` (resumable with ``--resume``).
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from usmdrive import params
from usmdrive.errors import UsageError
from usmdrive.modes import Direction, Mode
from usmdrive.sweep import (
    DriveKind,
    Point,
    Settings,
    check_setting,
    default_phase,
    parse_values,
    run_settings,
)

HELP = "run the motor to steady state over a grid of load, frequency, phase or parameters"

#: swept kind -> (option, row key)
KINDS = {
    "load": ("torque", "torque_nm"),
    "freq": ("freq", "freq_hz"),
    "phase": ("phase", "phase_deg"),
}


def _mode(text: str) -> Mode:
    key = text.strip().upper()
    aliases = {"STATOR": "STAT", "ROTOR": "ROT", "DIFFERENTIAL": "DIFF"}
    try:
        return Mode(aliases.get(key, key))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"invalid mode {text!r} (choose from STAT, ROT, DUAL, DIFF)"
        ) from None


def _direction(text: str) -> Direction:
    try:
        return Direction(text.strip().upper())
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid direction {text!r} (FWD or REV)") from None


def _count(text: str) -> int:
    """A whole number in 1..512 (worker processes, points per task)."""
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid count {text!r}") from None
    if not 1 <= n <= 512:
        raise argparse.ArgumentTypeError(f"{n} is outside 1..512")
    return n


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("kind", choices=["load", "freq", "phase", "grid"], help="what to sweep")
    parser.add_argument("--mode", type=_mode, default=Mode.STAT, help="STAT|ROT|DUAL|DIFF")
    parser.add_argument("--torque", default=None, help="load torque(s), N*m")
    parser.add_argument("--freq", default=None, help="drive frequency(ies), Hz (default 47500)")
    parser.add_argument(
        "--phase",
        default=None,
        help="phase(s) of the rotor signals, deg (default: the motor's best "
        "phase in DUAL/DIFF, 0 otherwise)",
    )
    parser.add_argument("--volt", default=None, help="drive amplitude(s), Vpp (default 300)")
    parser.add_argument("--direction", type=_direction, default=Direction.FWD, help="FWD|REV")
    parser.add_argument(
        "--drive",
        choices=["chain", "ideal"],
        default="chain",
        help="chain: voltages from the PWM, bridges and matching network "
        "(default); ideal: perfect sinusoids at the piezo",
    )
    parser.add_argument("--format", choices=["table", "json"], default="table")
    parser.add_argument(
        "--quiet",
        action="store_true",
        help="no progress bar (it is on stderr, and only on a terminal)",
    )
    parser.add_argument(
        "--plot",
        metavar="FILE.png",
        default=None,
        help="also draw the sweep as a PNG (published points overlaid where "
        "the sweep repeats a published experiment)",
    )
    grid = parser.add_argument_group("grid", "options of 'sweep grid'")
    grid.add_argument(
        "--preload",
        default=None,
        help="axial preload(s), N (short for --param contact.preload_n=...)",
    )
    grid.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="SECTION.NAME=RANGE",
        help="an axis over any parameter (names as 'usmdrive params'; "
        "'plant.' may be left out), e.g. contact.friction_coefficient="
        "0.08:0.1:0.01; repeatable, outermost first",
    )
    grid.add_argument(
        "--out",
        metavar="FILE.csv",
        default=None,
        help="results file, one row per point as it finishes (required)",
    )
    grid.add_argument(
        "--resume", action="store_true", help="skip the points FILE already has (same grid only)"
    )
    grid.add_argument("--force", action="store_true", help="overwrite an existing FILE")
    grid.add_argument(
        "--executor",
        choices=["inproc", "pool", "dask"],
        default=None,
        help="inproc: here (points of --drive ideal in lockstep batches); pool: "
        "local processes (the default where there is more than one core); dask: a "
        "dask.distributed cluster (--scheduler)",
    )
    grid.add_argument(
        "--workers", type=_count, default=None, help="pool size (default: every core)"
    )
    grid.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="dask scheduler address, e.g. tcp://127.0.0.1:8786",
    )
    grid.add_argument(
        "--batch",
        type=_count,
        default=None,
        help="points per task sent to a worker (default: automatic; one with the power "
        "chain, up to 64 with --drive ideal, whose points run in lockstep)",
    )
    grid.add_argument(
        "--log",
        metavar="FILE",
        default=None,
        help="append 'index<TAB>seconds' for every point this run computes",
    )


def _values(args: argparse.Namespace, name: str, default: float | None) -> list[float]:
    raw = getattr(args, name)
    if raw is None:
        if default is None:
            raise UsageError(f"--{name} is required for 'sweep {args.kind}'")
        return [default]
    values = parse_values(raw, name)
    check_setting(name, values)
    return values


#: columns of a sweep's rows (the swept one is moved first)
_COLUMNS = ("torque_nm", "freq_hz", "phase_deg", "speed_rpm", "power_w", "ripple_pct")


def _rows(points: list[Point], first: str) -> list[dict[str, float]]:
    rows = []
    for pt in points:
        values = (
            pt.settings.torque_nm,
            pt.settings.freq_hz,
            pt.settings.phase_deg,
            pt.speed_rpm,
            pt.power_w,
            pt.ripple_pct,
        )
        row = dict(zip(_COLUMNS, values, strict=True))
        rows.append({first: row.pop(first), **row})
    return rows


def _default_executor() -> str:
    """Every local core: a process pool where there are several, else this process."""
    return "pool" if (os.cpu_count() or 1) > 1 else "inproc"


def _refuse_grid_options(args: argparse.Namespace) -> None:
    given = [
        f"--{n}"
        for n in ("preload", "out", "scheduler", "workers", "log")
        if getattr(args, n) is not None
    ]
    given += [f"--{n}" for n in ("resume", "force") if getattr(args, n)]
    if args.param:
        given.append("--param")
    if args.executor is not None:
        given.append("--executor")
    if given:
        raise UsageError(f"{', '.join(given)}: only for 'sweep grid'")


def _run_kind(args: argparse.Namespace) -> int:
    _refuse_grid_options(args)
    p = params.load(args.params)
    option, first = KINDS[args.kind]
    plot = _plot_path(args.plot)
    freqs = _values(args, "freq", 47500.0)
    volts = _values(args, "volt", 300.0)
    torques = _values(args, "torque", None if option == "torque" else 0.0)
    if args.phase is None and option != "phase":
        phases = [default_phase(p.plant, args.mode, freqs[0])]
    else:
        phases = _values(args, "phase", None)
    for name, vals in (("freq", freqs), ("volt", volts), ("torque", torques), ("phase", phases)):
        if name != option and len(vals) != 1:
            raise UsageError(f"--{name}: 'sweep {args.kind}' takes one value, got {len(vals)}")
    grid = {
        "torque": [(freqs[0], phases[0], t) for t in torques],
        "freq": [(f, phases[0], torques[0]) for f in freqs],
        "phase": [(freqs[0], ph, torques[0]) for ph in phases],
    }[option]
    settings = [Settings(args.mode, f, volts[0], ph, t, args.direction) for f, ph, t in grid]
    from usmdrive.grid.progress import progress_bar

    points: list[Point] = []
    interrupted = False
    with progress_bar(len(settings), f"sweep {args.kind}", args.quiet) as bar:
        try:
            run_settings(
                p, settings, DriveKind(args.drive), lambda pt: (points.append(pt), bar.update(1))
            )
        except KeyboardInterrupt:
            interrupted = True  # the points computed so far are still printed
    rows = _rows(points, first)
    if plot is not None and not interrupted:
        from usmdrive.report.sweep_plot import plot_sweep

        plot_sweep(args.kind, points, p, phase_default=args.phase is None, path=plot)
    if args.format == "json":
        meta = {
            "mode": args.mode.value,
            "direction": args.direction.value,
            "vpp": volts[0],
            "drive": args.drive,
        }
        done = {"interrupted": True} if interrupted else {}
        json.dump({"sweep": args.kind, **meta, **done, "rows": rows}, sys.stdout)
        sys.stdout.write("\n")
    else:
        cols = [first, *(c for c in _COLUMNS if c != first)]
        sys.stdout.write("  ".join(f"{c:>10}" for c in cols) + "\n")
        for row in rows:
            sys.stdout.write("  ".join(f"{row[c]:>10.6g}" for c in cols) + "\n")
    if interrupted:
        sys.stdout.flush()
        sys.stderr.write(f"usmdrive: interrupted: {len(rows)} of {len(settings)} points printed\n")
        return 128 + signal.SIGINT
    return 0


def _plot_path(text: str | None) -> Path | None:
    if text is None:
        return None
    path = Path(text)
    if path.suffix.lower() != ".png":
        raise UsageError(f"--plot: {text!r} must end in .png")
    if not path.parent.is_dir():
        raise UsageError(f"--plot: no directory {str(path.parent)!r}")
    return path


def _run_grid(args: argparse.Namespace) -> int:
    from usmdrive import grid

    if args.format != "table":
        raise UsageError("--format: 'sweep grid' writes CSV to --out")
    if args.out is None:
        raise UsageError("--out FILE.csv is required for 'sweep grid'")
    out = Path(args.out)
    if out.suffix.lower() != ".csv":
        raise UsageError(f"--out: {args.out!r} must end in .csv")
    if not out.parent.is_dir():
        raise UsageError(f"--out: no directory {str(out.parent)!r}")
    if out.exists() and out.stat().st_size > 0 and not (args.resume or args.force):
        raise UsageError(
            f"--out: {args.out} exists; --resume to continue it, --force to overwrite it"
        )
    if args.resume and args.force:
        raise UsageError("--resume and --force exclude each other")
    executor = grid.ExecutorKind(args.executor or _default_executor())
    if executor is grid.ExecutorKind.DASK and not args.scheduler:
        raise UsageError("--executor dask needs --scheduler ADDRESS")
    if args.scheduler and executor is not grid.ExecutorKind.DASK:
        raise UsageError("--scheduler is only for --executor dask")
    if args.workers is not None and executor is not grid.ExecutorKind.POOL:
        raise UsageError("--workers is only for --executor pool")
    plot = _plot_path(args.plot)
    p = params.load(args.params)
    axes = list(args.param)
    if args.preload is not None:
        axes.insert(0, f"plant.contact.preload_n={args.preload}")
    settings = {"freq": args.freq, "phase": args.phase, "volt": args.volt, "torque": args.torque}
    spec = grid.build(
        p,
        args.mode,
        direction=args.direction,
        drive=DriveKind(args.drive),
        settings=settings,
        param_axes=axes,
    )
    if plot is not None:
        from usmdrive.report.sweep_plot import check_grid_plot

        check_grid_plot(spec)
    with grid.stop_on_signals(grid.StopFlag()) as stop:
        run = grid.run_grid(
            spec,
            out,
            resume=args.resume,
            executor=executor,
            workers=args.workers,
            scheduler=args.scheduler,
            batch=args.batch,
            log=Path(args.log) if args.log else None,
            quiet=args.quiet,
            stop=stop,
        )
    have = run.skipped + run.computed
    if run.interrupted:
        sys.stderr.write(
            f"usmdrive: interrupted: {have} of {run.total} points in {out} (--resume continues)\n"
        )
        return 128 + (run.signum or signal.SIGINT)
    if not args.quiet:
        sys.stderr.write(
            f"usmdrive: {run.computed} points computed, {run.skipped} already in {out}\n"
        )
    if plot is not None:
        from usmdrive.report.sweep_plot import plot_grid

        plot_grid(spec, grid.read_rows(out), plot)
    return 0


def run(args: argparse.Namespace) -> int:
    if args.kind == "grid":
        return _run_grid(args)
    return _run_kind(args)
