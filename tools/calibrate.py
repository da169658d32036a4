#!/usr/bin/env python3
"""Fit the free plant parameters to the published measurements and write the set.

The fit uses the load curves of Dong & Xu 2023: the stator alone at 47.5 kHz, the
rotor alone at 48.0 kHz and the dual drive (same direction, 47.5 kHz, its best phase),
speed at 0–0.4 N·m and the stall torques 0.65, 0.5 and 0.83 N·m; and one qualitative
figure, that the differential drive runs slower than either single mode. The free
parameters are the fields whose source says ``fit:`` in ``usmdrive.params.plant``;
everything else keeps its stated value. The model evaluated is the steady state of the
same equations the time-domain plant integrates (:mod:`usmdrive.plant.steady`); the
differential drive, whose speed ripples, is run in time.

The fit is local: it starts from the shipped set (``--starts`` adds random restarts).

Usage::

    python tools/calibrate.py            # fit, print the table, write the parameter file
    python tools/calibrate.py --dry-run  # fit and print only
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
    ("plant.rotor.quality_factor", 30.0, 1000.0),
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
STALL_BAND = 0.10  #: accepted relative misfit of a stall torque
DUAL_BAND = 0.08  #: accepted relative misfit of a dual-mode speed
#: power of the band-scaled misfit fed to the least squares: the sum of its
#: 2·SHARPNESS-th powers is minimised, close to minimising the worst point (2 left the
#: dual curve's end or the stator's no-load speed just outside its band, 3 does not)
SHARPNESS = 3.0

#: which dual-driven figures enter the fit: none, the no-load speed only, or all
DUAL_CHOICES = ("none", "no-load", "all")


def residuals(p: params.Params, dual: str = "none", differential: bool = False) -> np.ndarray:
    """Relative misfit of speeds (each table point) and stall torques of the single
    modes; with ``dual`` = ``"no-load"`` also the dual no-load speed (the one figure that
    says how the rotor responds at 47.5 kHz), with ``"all"`` the whole dual curve; with
    ``differential`` the differential drive's excess over the rotor alone."""
    c = curves(p)
    res = []
    for key, table in (("stator", STATOR), ("rotor", ROTOR)):
        curve = c[key]
        for t, rpm in zip(TORQUES, table, strict=True):
            res.append((curve.speed_at(t) * RPM_PER_RAD_S - rpm) / rpm)  # type: ignore[attr-defined]
        res.append((curve.stall_torque - STALL_TORQUE[key]) / STALL_TORQUE[key])  # type: ignore[attr-defined]
    if dual != "none":
        from usmdrive.plant.phasing import best_phase_deg
        from usmdrive.plant.steady import load_curve

        motor = Motor(p.plant)
        phi = best_phase_deg(motor, 47500.0)
        curve = load_curve(motor, ideal_drive(Mode.DUAL, 47500.0, 300.0, phi), 50)
        table = DUAL if dual == "all" else DUAL[:1]
        for t, rpm in zip(TORQUES, table, strict=False):
            res.append((curve.speed_at(t) * RPM_PER_RAD_S - rpm) / rpm)
        if dual == "all":
            res.append((curve.stall_torque - STALL_TORQUE["dual"]) / STALL_TORQUE["dual"])
    if differential:
        res.append(differential_excess(p))
    return np.array(res)


#: the differential drive's mean speed, at most this fraction of the rotor alone's
DIFF_RATIO = 0.9
#: band of the differential residual (its ratio to the rotor alone)
DIFF_BAND = 0.1


def differential_excess(p: params.Params, torque: float = 0.1) -> float:
    """How far the differential drive runs above ``DIFF_RATIO`` of the rotor alone, both
    at 47.5 kHz and ``torque`` N·m (0 when it is slower: a one-sided target).

    Dong & Xu: the opposite-direction mode is slower than either single mode. The
    steady solver has no DIFF (its speed ripples with the rotor angle), so this is the
    time-domain run the tests check (:func:`usmdrive.sweep.differential_speeds`).
    """
    from usmdrive.sweep import Settings, Sweep, differential_speeds

    (rotor,) = Sweep(p.plant).run([Settings(Mode.ROT, 47500.0, 300.0, 0.0, torque)])
    # magnitudes: a differential drive the rotor's wave turns backwards is no slower
    ratio = abs(float(differential_speeds(p.plant, torque).mean())) / max(rotor.speed_rpm, 1e-6)
    return max(0.0, ratio - DIFF_RATIO)


def bands(dual: str, differential: bool = False) -> np.ndarray:
    """Acceptance band of each residual: 5 % on single-mode speeds, 10 % on stall
    torques, 8 % on dual speeds, ``DIFF_BAND`` on the differential ratio."""
    single = [SPEED_BAND] * len(TORQUES) + [STALL_BAND]
    extra = {"none": [], "no-load": [DUAL_BAND],
             "all": [DUAL_BAND] * len(TORQUES) + [STALL_BAND]}[dual]
    return np.array(single + single + extra + ([DIFF_BAND] if differential else []))


def fit(p0: params.Params, starts: int = 1, seed: int = 1, dual: str = "none",
        differential: bool = False) -> params.Params:
    """Least squares of ``(r / band)^SHARPNESS`` (r the relative misfit): the power pulls
    the fit toward the worst point, close to a minimax fit against the acceptance
    bands."""
    names = [n for n, _, _ in FREE]
    lo = np.log([lo for _, lo, _ in FREE])
    hi = np.log([hi for _, _, hi in FREE])
    described = {r["name"]: r["value"] for r in params.describe(p0)}
    x0 = np.clip(np.log([described[n] for n in names]), lo + 1e-9, hi - 1e-9)

    band = bands(dual, differential)

    def fun(x: np.ndarray) -> np.ndarray:
        try:
            scaled = residuals(_with(p0, dict(zip(names, np.exp(x), strict=True))), dual,
                               differential) / band
        except Exception:  # a trial point outside the model's domain: penalise it
            return np.full(band.size, 100.0)
        return np.sign(scaled) * np.abs(scaled) ** SHARPNESS

    rng = np.random.default_rng(seed)
    best = None
    for k in range(starts):
        xs = x0 if k == 0 else lo + (hi - lo) * rng.uniform(0.2, 0.8, size=x0.size)
        sol = least_squares(fun, xs, bounds=(lo, hi), diff_step=1e-3, max_nfev=300)
        print(f"start {k}: cost {sol.cost:.5f}", file=sys.stderr)
        if best is None or sol.cost < best.cost:
            best = sol
    assert best is not None
    return _with(p0, dict(zip(names, np.exp(best.x), strict=True)))


def write(p: params.Params, path: Path) -> None:
    """Rewrite the fitted values in place, keeping the file's layout and other tables."""
    described = {r["name"]: r["value"] for r in params.describe(p)}
    rewrite(path, {name: described[name]
                   for name, _, _ in FREE}, "calibrate")


def report(p: params.Params) -> None:
    from usmdrive.plant.steady import load_curve

    c = curves(p)
    motor = Motor(p.plant)
    from usmdrive.plant.phasing import best_phase_deg

    phi = best_phase_deg(motor, 47500.0)
    dual = load_curve(motor, ideal_drive(Mode.DUAL, 47500.0, 300.0, phi), 80)
    print(f"best phase for DUAL at 47.5 kHz: {phi:.1f} deg")
    print("T (N*m) | stator model/paper | rotor model/paper | dual model/paper")
    for i, t in enumerate(TORQUES):
        s = c["stator"].speed_at(t) * RPM_PER_RAD_S  # type: ignore[attr-defined]
        r = c["rotor"].speed_at(t) * RPM_PER_RAD_S  # type: ignore[attr-defined]
        d = dual.speed_at(t) * RPM_PER_RAD_S
        print(f"{t:.1f} | {s:6.2f} / {STATOR[i]:5.1f} | {r:6.2f} / {ROTOR[i]:5.1f}"
              f" | {d:6.2f} / {DUAL[i]:5.1f}")
    stall = (c["stator"].stall_torque, c["rotor"].stall_torque, dual.stall_torque)  # type: ignore[attr-defined]
    print(f"stall (N*m): stator {stall[0]:.3f} / 0.65, rotor {stall[1]:.3f} / 0.5,"
          f" dual {stall[2]:.3f} / 0.83")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dry-run", action="store_true", help="do not write the parameter file")
    ap.add_argument("--starts", type=int, default=1, help="random restarts of the fit")
    ap.add_argument("--seed", type=int, default=1, help="seed of the restarts")
    ap.add_argument("--dual", choices=DUAL_CHOICES, default="all",
                    help="dual-driven figures that enter the fit (default: the whole dual"
                         " curve and its stall torque; no-load: its no-load speed only)")
    ap.add_argument("--no-differential", action="store_true",
                    help="leave out the target that the differential drive runs slower than"
                         " the rotor alone")
    args = ap.parse_args(argv)
    p0 = params.load()
    p = fit(p0, args.starts, args.seed, args.dual, not args.no_differential)
    for name, _, _ in FREE:
        print(f"{name} = {dict((r['name'], r['value']) for r in params.describe(p))[name]:.6g}")
    report(p)
    if not args.dry_run:
        path = published_path()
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
