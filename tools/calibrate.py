#!/usr/bin/env python3
"""Fit the free plant parameters to the published measurements and write the set.

The fit uses the load curves of Dong & Xu 2023: the stator alone at 47.5 kHz, the
rotor alone at 48.0 kHz and the dual drive (same direction, 47.5 kHz, its best phase),
speed at 0–0.4 N·m and the stall torques 0.65, 0.5 and 0.83 N·m; and the differential
drive (opposite directions, 47.5 kHz): its no-load speed near the difference of the
single modes', slower than either single mode at every load of the table and still
turning at 0.4 N·m. The free
parameters are the fields whose source says ``fit:`` in ``usmdrive.params.plant``;
everything else keeps its stated value. The model evaluated is the steady state of the
same equations the time-domain plant integrates (:mod:`usmdrive.plant.steady`); the
differential drive, whose speed ripples, is run in time.

The fit is local: it starts from the shipped set (``--starts`` adds random restarts).

Usage::

    python tools/calibrate.py            # fit, print the table, write the parameter file
    python tools/calibrate.py --dry-run  # fit and print only
    python tools/calibrate.py --params src/usmdrive/data/point_contact_motor.toml
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from param_file import published_path, rewrite
from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.motor import RPM_PER_RAD_S
from usmdrive.plant.published import DUAL, ROTOR, STALL_TORQUE, STATOR, TORQUES

#: (dotted parameter name, lower bound, upper bound); fitted in log space
FREE = [
    ("plant.stator.force_factor_n_per_v", 0.02, 5.0),
    ("plant.stator.quality_factor", 30.0, 1000.0),
    ("plant.rotor.force_factor_n_per_v", 0.02, 5.0),
    ("plant.rotor.quality_factor", 10.0, 1000.0),
    ("plant.rotor.modal_mass_kg", 0.02, 0.5),
    ("plant.contact.friction_coefficient", 0.02, 0.6),
    ("plant.contact.normal_stiffness_n_per_m3", 1e11, 1e15),
    ("plant.contact.tangential_stiffness_n_per_m3", 1e9, 1e15),
    ("plant.contact.friction_rate_speed_m_per_s", 3e-3, 3.0),
    ("plant.contact.layer_rate_speed_m_per_s", 3e-3, 1e3),
    ("plant.mechanics.bearing_viscous_n_m_s", 1e-5, 0.2),
]


def _with(p: params.Params, values: dict[str, float]) -> params.Params:
    mapping = params.to_mapping(p)
    for name, value in values.items():
        node = mapping
        *path, leaf = name.split(".")
        for part in path:
            node = node[part]
        node[leaf] = float(value)
    return params.from_dict(mapping)


def curves(p: params.Params, points: int = 80) -> dict[str, object]:
    """Steady load curves of the fitted modes and the dual prediction."""
    from usmdrive.plant.steady import load_curve

    motor = Motor(p.plant)
    return {
        "stator": load_curve(motor, ideal_drive(Mode.STAT, 47500.0, 300.0), points),
        "rotor": load_curve(motor, ideal_drive(Mode.ROT, 48000.0, 300.0), points),
    }


SPEED_BAND = 0.05  #: accepted relative misfit of a single-mode speed
STALL_BAND = 0.10  #: accepted relative misfit of a single-mode stall torque
DUAL_BAND = 0.06  #: accepted relative misfit of a loaded dual-mode speed
DUAL_NO_LOAD_BAND = 0.03  #: accepted relative misfit of the dual no-load speed
DUAL_STALL_BAND = 0.05  #: accepted relative misfit of the dual stall torque
#: accepted relative misfit of the differential no-load speed against the difference of
#: the single modes' no-load speeds
DIFF_NO_LOAD_BAND = 0.15
#: power of the band-scaled misfit fed to the least squares: the sum of its
#: 2·SHARPNESS-th powers is minimised, close to minimising the worst point (2 left the
#: dual curve's end or the stator's no-load speed just outside its band, 3 does not)
SHARPNESS = 3.0

#: which dual-driven figures enter the fit: none, the no-load speed only, or all
DUAL_CHOICES = ("none", "no-load", "all")

#: the differential drive's speed, at most this fraction of the slower single mode's
DIFF_RATIO = 0.9
#: band of that one-sided residual (its ratio to the slower single mode)
DIFF_BAND = 0.1
#: the differential drive must still turn at the table's largest load at this speed, rpm
DIFF_TURNING_RPM = 2.0


def differential_table(p: params.Params) -> np.ndarray:
    """Mean speeds (rpm) of the differential drive at the table's loads, 47.5 kHz, its
    best phase: the time-domain sweep the report runs (the steady solver has no DIFF,
    whose speed ripples with the rotor angle)."""
    from usmdrive.sweep import Settings, Sweep, default_phase

    phase = default_phase(p.plant, Mode.DIFF, 47500.0)
    points = Sweep(p.plant).run([Settings(Mode.DIFF, 47500.0, 300.0, phase, t)
                                 for t in TORQUES], ripple=False)
    return np.array([pt.speed_rpm for pt in points])


def targets(p: params.Params, dual: str = "all", differential: bool = True
            ) -> list[tuple[str, float, float]]:
    """Every target of the fit as (name, misfit, band); a target holds when
    ``|misfit| <= band``.

    Single modes (stator at 47.5 kHz, rotor at 48.0 kHz): relative misfit of each table
    speed and of the stall torque. Dual (``dual`` = ``"no-load"``: its no-load speed
    only; ``"all"``: also the loaded speeds and the stall torque). Differential
    (``differential``): its no-load speed against the difference of the single modes',
    a one-sided ``max(0, DIFF/slower single − DIFF_RATIO)`` at each load, and a
    one-sided shortfall below ``DIFF_TURNING_RPM`` at the largest load.
    """
    c = curves(p)
    out: list[tuple[str, float, float]] = []
    singles = {}
    for key, table in (("stator", STATOR), ("rotor", ROTOR)):
        curve = c[key]
        model = [curve.speed_at(t) * RPM_PER_RAD_S for t in TORQUES]  # type: ignore[attr-defined]
        singles[key] = model
        for t, rpm, m in zip(TORQUES, table, model, strict=True):
            out.append((f"{key} {t:.1f} N*m", (m - rpm) / rpm, SPEED_BAND))
        out.append((f"{key} stall", (curve.stall_torque - STALL_TORQUE[key])  # type: ignore[attr-defined]
                    / STALL_TORQUE[key], STALL_BAND))
    if dual != "none":
        from usmdrive.plant.phasing import best_phase_deg
        from usmdrive.plant.steady import load_curve

        motor = Motor(p.plant)
        phi = best_phase_deg(motor, 47500.0)
        curve = load_curve(motor, ideal_drive(Mode.DUAL, 47500.0, 300.0, phi), 50)
        table = DUAL if dual == "all" else DUAL[:1]
        for t, rpm in zip(TORQUES, table, strict=False):
            band = DUAL_NO_LOAD_BAND if t == 0.0 else DUAL_BAND
            out.append((f"dual {t:.1f} N*m", (curve.speed_at(t) * RPM_PER_RAD_S - rpm) / rpm,
                        band))
        if dual == "all":
            out.append(("dual stall", (curve.stall_torque - STALL_TORQUE["dual"])
                        / STALL_TORQUE["dual"], DUAL_STALL_BAND))
    if differential:
        diff = differential_table(p)
        gap = singles["stator"][0] - singles["rotor"][0]
        out.append(("differential no load", (diff[0] - gap) / gap, DIFF_NO_LOAD_BAND))
        for t, d, s, r in zip(TORQUES, diff, singles["stator"], singles["rotor"], strict=True):
            ratio = abs(d) / max(min(s, r), 1e-6)
            out.append((f"differential slower {t:.1f} N*m", max(0.0, ratio - DIFF_RATIO),
                        DIFF_BAND))
        out.append(("differential turning 0.4 N*m",
                    max(0.0, 1.0 - diff[-1] / DIFF_TURNING_RPM), 0.5))
    return out


def residuals(p: params.Params, dual: str = "all", differential: bool = True) -> np.ndarray:
    """The misfits of :func:`targets`."""
    return np.array([m for _, m, _ in targets(p, dual, differential)])


def bands(p: params.Params, dual: str = "all", differential: bool = True) -> np.ndarray:
    """The bands of :func:`targets` (evaluates them; use :func:`targets` for both)."""
    return np.array([b for _, _, b in targets(p, dual, differential)])


def fit(p0: params.Params, starts: int = 1, seed: int = 1, dual: str = "all",
        differential: bool = True) -> params.Params:
    """Least squares of ``(r / band)^SHARPNESS`` (r the misfit): the power pulls the fit
    toward the worst point, close to a minimax fit against the acceptance bands.

    A fit that lowers the cost of the start by less than ``KEEP`` (relative) returns the
    start unchanged: a fit from its own result lands on it exactly.
    """
    names = [n for n, _, _ in FREE]
    lo = np.log([lo for _, lo, _ in FREE])
    hi = np.log([hi for _, _, hi in FREE])
    described = {r["name"]: r["value"] for r in params.describe(p0)}
    x0 = np.clip(np.log([described[n] for n in names]), lo + 1e-9, hi - 1e-9)
    size = len(targets(p0, dual, differential))

    def fun(x: np.ndarray) -> np.ndarray:
        try:
            found = targets(_with(p0, dict(zip(names, np.exp(x), strict=True))), dual,
                            differential)
        except Exception:  # a trial point outside the model's domain: penalise it
            return np.full(size, 100.0)
        scaled = np.array([m / b * (REQUIRED_WEIGHT if _required(name) else 1.0)
                           for name, m, b in found])
        return np.sign(scaled) * np.abs(scaled) ** SHARPNESS

    start_cost = 0.5 * float(np.sum(fun(x0) ** 2))
    rng = np.random.default_rng(seed)
    best = None
    for k in range(starts):
        xs = x0 if k == 0 else lo + (hi - lo) * rng.uniform(0.2, 0.8, size=x0.size)
        sol = least_squares(fun, xs, bounds=(lo, hi), diff_step=1e-3, max_nfev=300)
        print(f"start {k}: cost {sol.cost:.6g} (from {start_cost:.6g})", file=sys.stderr)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    if best.cost >= start_cost * (1.0 - KEEP):
        return p0
    return _with(p0, dict(zip(names, np.exp(best.x), strict=True)))


#: the published measurements (Table 1's single-mode speeds and stall torques, the dual
#: drive's curve and stall torque) must hold whatever the rest: their band-scaled misfit
#: counts this much more in the fit than the differential drive's kinematic targets
REQUIRED_WEIGHT = 1.5


def _required(name: str) -> bool:
    """Whether the target ``name`` is a published measurement (stator, rotor, dual)."""
    return name.startswith(("stator ", "rotor ", "dual "))


#: smallest relative lowering of the cost for which a fit replaces its start
KEEP = 1e-3


def write(p: params.Params, path: Path) -> None:
    """Rewrite the fitted values in place, keeping the file's layout and other tables."""
    described = {r["name"]: r["value"] for r in params.describe(p)}
    rewrite(path, {name: described[name]
                   for name, _, _ in FREE}, "calibrate")


def report(p: params.Params, dual: str = "all", differential: bool = True) -> bool:
    """Print every target with its misfit and band; True when all hold."""
    from usmdrive.plant.phasing import best_phase_deg

    print(f"best phase for DUAL at 47.5 kHz: {best_phase_deg(Motor(p.plant), 47500.0):.1f} deg")
    ok = True
    for name, misfit, band in targets(p, dual, differential):
        held = abs(misfit) <= band
        ok &= held
        print(f"{name:34s} {misfit:+9.4f}  band {band:.3f}  {'ok' if held else 'MISSED'}")
    if differential:
        diff = differential_table(p)
        print("differential (rpm): " + " ".join(f"{v:.2f}" for v in diff))
    return ok


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true", help="do not write the parameter file")
    ap.add_argument("--params", type=Path, default=None, metavar="FILE",
                    help="fit the set in FILE (overlaid on the published motor) and write it"
                         " back there (default: the published motor's own file)")
    ap.add_argument("--starts", type=int, default=1, help="random restarts of the fit")
    ap.add_argument("--seed", type=int, default=1, help="seed of the restarts")
    ap.add_argument("--dual", choices=DUAL_CHOICES, default="all",
                    help="dual-driven figures that enter the fit (default: the whole dual"
                         " curve and its stall torque; no-load: its no-load speed only)")
    ap.add_argument("--no-differential", action="store_true",
                    help="leave out the differential drive's targets")
    args = ap.parse_args(argv)
    path = published_path() if args.params is None else args.params
    if not path.is_file():
        print(f"calibrate: {path}: no such file", file=sys.stderr)
        return 2
    p0 = params.load(path)
    differential = not args.no_differential
    p = fit(p0, args.starts, args.seed, args.dual, differential)
    described = {r["name"]: r["value"] for r in params.describe(p)}
    for name, _, _ in FREE:
        print(f"{name} = {described[name]:.6g}")
    report(p, args.dual, differential)
    if not args.dry_run:
        write(p, path)
        print(f"wrote {path.name}", file=sys.stderr)
        # The matching network is sized for the piezo loads: re-derive it for the new plant.
        import size_network

        size_network.write(path)
        # So is the stator's conductance to the bench, for the warm-up it must show.
        import size_thermal

        size_thermal.write(path)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
