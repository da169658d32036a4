"""``usmdrive report DIR``: the paper's experiments on the emulator, as figures and Markdown."""

from __future__ import annotations

import argparse
import sys

from usmdrive import params
from usmdrive.commands.out_dir import output_directory
from usmdrive.sweep import DriveKind

HELP = "run the paper's experiments on the emulator; PNG figures and DIR/report.md"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("directory", metavar="DIR", help="where the report goes (created)")
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into DIR even if it is not empty (files are replaced)",
    )
    parser.add_argument(
        "--drive",
        choices=["chain", "ideal"],
        default="chain",
        help="chain: voltages from the power chain (default); ideal: perfect "
        "sinusoids at the piezo",
    )
    parser.add_argument(
        "--quick",
        action="store_true",
        help="coarse grids (250 Hz, 0.05-0.1 N*m steps): seconds, not a minute",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from usmdrive.report.build import write_report
    from usmdrive.report.experiments import Plan

    directory = output_directory(args.directory, args.force)
    p = params.load(args.params)
    drive = DriveKind(args.drive)
    plan = Plan.quick(drive) if args.quick else Plan.full(drive)
    directory.mkdir(exist_ok=True)
    label = (
        f"parameters {args.params} over the published motor"
        if args.params
        else "the published motor's parameter set"
    )
    write_report(directory, p, plan, quiet=args.quiet, params_label=label)
    if not args.quiet:
        sys.stderr.write(f"usmdrive: report in {directory / 'report.md'}\n")
    return 0
