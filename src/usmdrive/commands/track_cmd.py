"""``usmdrive track PORT``: run a reference frequency tracker against a drive's port."""

from __future__ import annotations

import argparse
import json
import sys

from usmdrive import params
from usmdrive.control import PhaseTracker, SpeedTracker
from usmdrive.errors import UsageError
from usmdrive.host import DriveClient

HELP = "track the motor's resonance (phase) or hold a speed by frequency, print metrics"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", help="serial port of the drive (or its --link path)")
    parser.add_argument("--method", choices=["phase", "speed"], default="phase")
    parser.add_argument(
        "--target",
        type=float,
        default=None,
        metavar="RPM",
        help="speed set point for --method speed, rpm",
    )
    parser.add_argument(
        "--duration",
        type=float,
        default=10.0,
        metavar="S",
        help="how long to track, s (simulated with --virtual)",
    )
    parser.add_argument(
        "--period", type=float, default=0.02, metavar="S", help="tracker iteration period, s"
    )
    parser.add_argument(
        "--virtual",
        action="store_true",
        help="the drive runs a virtual clock: advance it with SYST:STEP",
    )
    parser.add_argument(
        "--no-start", action="store_true", help="do not switch the output on first (it already is)"
    )
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")


def run(args: argparse.Namespace) -> int:
    if not 0.0 < args.duration <= 86400.0:
        raise UsageError(f"--duration must be in (0, 86400] s, got {args.duration:g}")
    if args.method == "speed" and args.target is None:
        raise UsageError("--method speed needs --target RPM")
    # The clamped capacitance is the motor's datasheet value: the parameter set's.
    c0 = params.load(args.params).plant.stator.clamped_capacitance_f
    with DriveClient(args.port, timeout=max(10.0, 5 * args.period + 5.0)) as drive:
        # A virtual-clock drive tracked in real time never moves; the other way round
        # every SYST:STEP is refused: say so before anything is switched on.
        drive.require_clock(virtual=args.virtual, flag="--virtual")
        if not args.no_start:
            drive.set_output(True)
        common = {"c0_f": c0, "period_s": args.period, "virtual": args.virtual}
        tracker = (
            PhaseTracker(drive, **common)
            if args.method == "phase"
            else SpeedTracker(drive, target_rpm=args.target, **common)
        )
        result = tracker.run(args.duration)
    summary = result.summary()
    if args.json:
        json.dump(summary, sys.stdout)
        sys.stdout.write("\n")
    else:
        for key, value in summary.items():
            sys.stdout.write(f"{key}: {value}\n")
    return 0
