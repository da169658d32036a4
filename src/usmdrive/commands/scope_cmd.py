"""``usmdrive scope``: switch-exact waveforms of the four channels into CSV and VCD.

``DIR/waveforms.csv`` is one header line (units in the column names) and rows, as every
CSV reader takes it; what the capture was (setting, load, registers, window) is in
``DIR/waveforms.json``; ``DIR/gates.vcd`` has the gate edges on the same time base.
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from usmdrive import params
from usmdrive.commands.out_dir import output_directory
from usmdrive.errors import UsageError
from usmdrive.modes import Direction, Mode
from usmdrive.power.pwm import CHANNELS
from usmdrive.power.scope import (
    MAX_SAMPLES,
    ScopeResult,
    ScopeSettings,
    check_recording,
    recorded_ticks,
)
from usmdrive.power.vcd_export import GATES, write_gates_vcd

HELP = (
    "run the switch-exact power chain from rest and record piezo, bridge and gate "
    "waveforms (waveforms.csv, waveforms.json, gates.vcd)"
)

_MODES = {
    "STAT": Mode.STAT,
    "STATOR": Mode.STAT,
    "ROT": Mode.ROT,
    "ROTOR": Mode.ROT,
    "DUAL": Mode.DUAL,
    "DIFF": Mode.DIFF,
    "DIFFERENTIAL": Mode.DIFF,
}

#: column name prefix -> (unit suffix, what it is) of the analog columns, per channel
_ANALOG = {
    "v": ("v", "piezo group voltage, V"),
    "vbr": ("v", "bridge output voltage, V"),
    "i": ("a", "primary (bridge output) current, A"),
    "ibus": ("a", "current drawn from the 12 V bus, A"),
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--mode", default="DUAL", help="STAT, ROT, DUAL or DIFF (default DUAL)")
    parser.add_argument("--dir", default="FWD", help="FWD or REV (default FWD)")
    parser.add_argument(
        "--freq",
        type=float,
        default=47500.0,
        metavar="HZ",
        help="drive frequency, 40000..60000 Hz (quantised to the PWM clock)",
    )
    parser.add_argument(
        "--phase",
        type=float,
        default=0.0,
        metavar="DEG",
        help="phase of A', B' against A, B, -180..180 deg",
    )
    parser.add_argument(
        "--volt",
        type=float,
        default=300.0,
        metavar="VPP",
        help="target piezo amplitude, 0..350 Vpp",
    )
    parser.add_argument(
        "--torque",
        type=float,
        default=0.0,
        metavar="NM",
        help="dynamometer load torque, 0..2 N*m (the motor is attached: "
        "contact and rotor load the piezo groups)",
    )
    parser.add_argument(
        "--linear-load",
        action="store_true",
        help="load the chain with the bare BVD branches instead of the motor",
    )
    parser.add_argument(
        "--settle",
        type=float,
        default=0.005,
        metavar="S",
        help="time with the output on before recording, s",
    )
    parser.add_argument(
        "--window", type=float, default=1e-4, metavar="W", help="recorded window, s (at most 0.02)"
    )
    parser.add_argument(
        "--stride",
        type=int,
        default=None,
        metavar="TICKS",
        help=f"sample every TICKS FPGA clock ticks (default 1, or the fewest that keep "
        f"the window within {MAX_SAMPLES} samples)",
    )
    parser.add_argument("--out", required=True, metavar="DIR", help="output directory")
    parser.add_argument(
        "--force",
        action="store_true",
        help="write into DIR even if it is not empty (the capture's files are replaced)",
    )


def auto_stride(window_s: float, frequency_hz: float, clock_hz: float) -> int:
    """The smallest stride, ticks, that records ``window_s`` (rounded up to whole PWM
    periods at ``frequency_hz``) in at most MAX_SAMPLES samples."""
    return max(1, math.ceil(recorded_ticks(window_s, frequency_hz, clock_hz) / MAX_SAMPLES))


def _settings(args: argparse.Namespace, clock_hz: float) -> ScopeSettings:
    mode = _MODES.get(str(args.mode).upper())
    if mode is None:
        raise UsageError(f"--mode must be STAT, ROT, DUAL or DIFF, got {args.mode!r}")
    direction = {"FWD": Direction.FWD, "REV": Direction.REV}.get(str(args.dir).upper())
    if direction is None:
        raise UsageError(f"--dir must be FWD or REV, got {args.dir!r}")
    for name in ("freq", "phase", "volt", "torque", "settle", "window"):
        if not math.isfinite(getattr(args, name)):
            raise UsageError(f"--{name} must be a finite number")
    if not 0.0 <= args.torque <= 2.0:
        raise UsageError(f"--torque must be in 0..2 N*m, got {args.torque:g}")
    stride = args.stride
    if stride is None:
        stride = auto_stride(args.window, args.freq, clock_hz) if args.window > 0 else 1
    settings = ScopeSettings(
        mode, direction, args.freq, args.phase, args.volt, args.settle, args.window, stride
    )
    check_recording(settings, clock_hz)
    return settings


def csv_columns() -> list[str]:
    """Names of the CSV's columns, units in the names: ``t_s``, ``vA_v``, …, ``gBp_b_lo``."""
    names = ["t_s"]
    for prefix, (unit, _) in _ANALOG.items():
        names += [f"{prefix}{c}_{unit}" for c in CHANNELS]
    return names + [f"g{c}_{g}" for c in CHANNELS for g in GATES]


def _column_meanings() -> dict[str, str]:
    out = {"t_s": "time since the start of the run (drive switched on), s"}
    for prefix, (unit, meaning) in _ANALOG.items():
        out.update({f"{prefix}{c}_{unit}": f"channel {c}: {meaning}" for c in CHANNELS})
    for c in CHANNELS:
        out.update({f"g{c}_{g}": f"channel {c}: gate {g}, 1 on, 0 off" for g in GATES})
    return out


def write_csv(path: Path, result: ScopeResult) -> None:
    """Write the waveforms: a header line, then t, piezo and bridge voltages, currents, gates."""
    w = result.waveforms
    gates = w.gates.reshape(len(w.t), -1).astype(int)
    table = np.column_stack([w.t, w.v_piezo, w.v_bridge, w.i_bridge, w.i_bus, gates])
    # 10 significant digits: a time of up to 10 s still resolves the 10 ns clock tick
    fmt = ["%.9e"] + ["%.6g"] * 16 + ["%d"] * gates.shape[1]
    with open(path, "w", encoding="ascii") as fh:
        np.savetxt(fh, table, delimiter=",", fmt=fmt, header=",".join(csv_columns()), comments="")


def window_ticks(result: ScopeResult, clock_hz: float) -> tuple[int, int]:
    """First and end tick of the recorded window (whole PWM periods from the first edge).

    The recording starts at a period start, where every gate's level is written as an
    edge; it holds whole periods, each with samples (the stride is below a period).
    """
    w = result.waveforms
    start = min(tick for tick, *_ in w.edges)
    period = round(clock_hz / result.produced_hz)
    last = round(float(w.t[-1]) * clock_hz)
    periods = (last - start) // period + 1
    return start, start + periods * period


def run(args: argparse.Namespace) -> int:
    p = params.load(args.params)
    clock_hz = p.power.pwm.clock_hz
    settings = _settings(args, clock_hz)  # every check before anything is made
    out = output_directory(args.out, args.force, "--out ")
    try:
        out.mkdir(exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out {out}: cannot create directory ({exc.strerror})") from exc
    date = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    load: dict[str, Any]
    if args.linear_load:
        from usmdrive.power.scope import run_scope

        result = run_scope(p, settings)
        load = {"load": "linear BVD branches, motor detached (torque has no effect)"}
    else:
        from usmdrive.sim.switch_stage import scope_with_plant

        result, speed = scope_with_plant(p, settings, args.torque)
        load = {"load": "motor attached", "rotor_speed_rpm": speed}
    start, end = window_ticks(result, clock_hz)
    ff = result.feed_forward
    meta = {
        "command": "usmdrive scope",
        "date": date,
        "mode": settings.mode.value,
        "direction": settings.direction.value,
        "phase_deg": settings.phase_deg,
        "volt_pp": settings.volt_pp,
        "frequency_requested_hz": settings.frequency_hz,
        "frequency_produced_hz": result.produced_hz,
        "torque_nm": args.torque,
        **load,
        "settle_s": settings.settle_s,
        "window_s": settings.window_s,
        "stride_ticks": settings.stride_ticks,
        "clock_hz": clock_hz,
        "window_start_tick": start,
        "window_end_tick": end,
        "window_start_s": start / clock_hz,
        "window_end_s": end / clock_hz,
        "pulse_width_counts": list(ff.width_counts),
        "trim_counts": [round(t, 2) for t in ff.trim_counts],
        "clamped": list(ff.clamped),
        "columns": _column_meanings(),
        "vcd": "gates.vcd: one time unit per clock tick, time 0 as t_s; ends at the window end",
    }
    write_csv(out / "waveforms.csv", result)
    with open(out / "waveforms.json", "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
        fh.write("\n")
    write_gates_vcd(out / "gates.vcd", result.waveforms.edges, clock_hz, end_tick=end, date=date)
    if any(ff.clamped):
        sys.stderr.write(
            "usmdrive scope: target amplitude not reachable at full pulse width "
            "on channel(s) "
            f"{[c for c, k in zip(CHANNELS, ff.clamped, strict=True) if k]}\n"
        )
    sys.stderr.write(f"wrote {out / 'waveforms.csv'}, waveforms.json and gates.vcd\n")
    return 0
