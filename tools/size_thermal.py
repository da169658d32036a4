#!/usr/bin/env python3
"""Re-derive the stator's thermal conductance to the bench and write it back.

The conductance is not measured; it is chosen so that the warm-up the papers' class of
motor shows holds: a cold start at the published operating point (stator alone,
47.5 kHz, 300 Vpp, 0.2 N·m) warms the stator by RISE_K in WARMUP_S. The heat is what
the plant dissipates there, so the conductance must be re-derived whenever the plant
is recalibrated: ``tools/calibrate.py`` runs this at its end, after the network. Only
``stator_to_ambient_w_per_k`` in ``[thermal]`` is rewritten.
"""

from __future__ import annotations

from pathlib import Path

from scipy.optimize import brentq

from param_file import rewrite, run_on_published
from usmdrive import params
from usmdrive.protocol import Interpreter
from usmdrive.sim import Engine

#: the warm-up to reproduce: stator temperature rise, K, over WARMUP_S, s
RISE_K = 20.0
WARMUP_S = 600.0
#: the run: stator alone at the published operating point, load torque, N·m
COMMANDS = b"MODE STAT;:FREQ 47500;:VOLT 300;:LOAD:TORQ 0.2;:OUTP ON\n"


def warmup_rise(p: params.Params, conductance_w_per_k: float) -> float:
    """Stator temperature rise (K) over WARMUP_S of the cold start, at a conductance."""
    mapping = params.to_mapping(p)
    mapping["thermal"]["stator_to_ambient_w_per_k"] = float(conductance_w_per_k)
    engine = Engine(params.from_dict(mapping))
    interp = Interpreter(engine.firmware)
    interp.feed(COMMANDS)
    before = float(interp.feed(b"MEAS:TEMP? STAT\n"))
    for _ in range(round(WARMUP_S / 60.0)):  # SYST:STEP takes at most 60 s
        interp.feed(b"SYST:STEP 60\n")
    return float(interp.feed(b"MEAS:TEMP? STAT\n")) - before


def size(p: params.Params) -> float:
    """The conductance (W/K) that gives RISE_K over WARMUP_S."""
    try:
        return float(brentq(lambda g: warmup_rise(p, g) - RISE_K, 0.05, 5.0, xtol=1e-3))
    except ValueError:  # no sign change: the rise is out of reach within the bracket
        raise SystemExit(f"size_thermal: no conductance in 0.05-5 W/K gives a {RISE_K:g} K"
                         f" rise in {WARMUP_S:g} s ({warmup_rise(p, 0.05):.1f} to"
                         f" {warmup_rise(p, 5.0):.1f} K)") from None


def write(path: Path) -> None:
    """Size the conductance for the set in ``path`` (overlaid on the published motor) and
    rewrite its line."""
    g = round(size(params.load(path)), 3)
    rewrite(path, {"thermal.stator_to_ambient_w_per_k": g}, "size_thermal")
    print(f"stator_to_ambient_w_per_k = {g!r}")


def main() -> int:
    return run_on_published(write)


if __name__ == "__main__":
    raise SystemExit(main())
