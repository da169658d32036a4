"""Running every experiment of the paper and writing figures and ``report.md``."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from usmdrive.grid.progress import progress_bar
from usmdrive.modes import Mode
from usmdrive.params import Params
from usmdrive.plant import RPM_PER_RAD_S
from usmdrive.plant.published import (
    BEST_FREQUENCY_HZ,
    DUAL,
    NO_LOAD_SPEED,
    SINGLES_SUM,
    STALL_TORQUE,
    TORQUES,
)
from usmdrive.report import contact_models
from usmdrive.report import experiments as ex
from usmdrive.report.figures import (
    Panel,
    Series,
    Startup,
    line_figure,
    power_figure,
    save,
    stacked_figure,
    startup_figure,
)
from usmdrive.report.page import Comparison, FigureLink, markdown, write_json
from usmdrive.report.published import (
    LOAD_TABLES,
    PRELOAD_N,
    Conditions,
    freq_overlay,
    load_overlay,
    power_overlay,
)
from usmdrive.sweep import DriveKind

MODE_NAMES = ex.MODE_NAMES


@dataclass(frozen=True)
class Report:
    """What a report run produced.

    Attributes
    ----------
    rows : tuple of Comparison
        Every published-against-emulator value.
    figures : dict
        File name -> the figure drawn (before saving).
    sweeps : dict
        (kind, mode) -> the sweep run.
    startup : Startup
        The start-up transient.
    point_sweeps : dict
        (kind, mode) -> the load sweeps under the point-contact model's set.
    point_startup : Startup
        The start-up under the point-contact model's set.
    """

    rows: tuple[Comparison, ...]
    figures: dict[str, Figure]
    sweeps: dict[tuple[str, Mode], ex.SweepResult]
    startup: Startup
    point_sweeps: dict[tuple[str, Mode], ex.SweepResult]
    point_startup: Startup


def _conditions(p: Params, mode: Mode) -> Conditions:
    return Conditions(mode, ex.VPP, p.plant.contact.preload_n)


def run_experiments(p: Params, plan: ex.Plan, quiet: bool = True, point: Params | None = None
                    ) -> tuple[dict[tuple[str, Mode], ex.SweepResult], Startup,
                               dict[tuple[str, Mode], ex.SweepResult], Startup | None]:
    """Every sweep of ``plan`` and the start-up, then (with a ``point`` contact set) its
    load sweeps and start-up, with one progress bar over all points."""
    sweeps = plan.sweeps()
    total = sum(s.count for s in sweeps)
    if point is not None:
        total += sum(s.count for s in contact_models.load_sweeps(plan))
    bar = progress_bar(total, "report", quiet)
    results = {}
    point_results: dict[tuple[str, Mode], ex.SweepResult] = {}
    point_start = None
    try:
        for sweep in sweeps:
            bar.set_description(f"{sweep.kind} {sweep.mode.value}")
            results[(sweep.kind, sweep.mode)] = ex.run_sweep(
                p, sweep, plan.drive, lambda _pt: bar.update(1))
        bar.set_description("start-up")
        start = ex.startup(p)
        if point is not None:
            bar.set_description("point contact")
            point_results, point_start = contact_models.run(point, plan,
                                                            lambda _pt: bar.update(1))
    finally:
        bar.close()
    return results, start, point_results, point_start


CLAIMS = "The paper's claims"


def _stall_of(sweeps: dict[tuple[str, Mode], ex.SweepResult], mode: Mode) -> float:
    res = sweeps[("curve", mode)]
    return ex.stall(res.x, res.speeds)[0]


def claims(sweeps: dict[tuple[str, Mode], ex.SweepResult], published: bool = True
           ) -> list[Comparison]:
    """The paper's headline claims, published against emulated: what the second vibrator
    adds (speed and torque gain), the differential drive slower than either single mode
    (and near the kinematic difference ``v_s − v_r``), the dual drive near the sum of the
    single modes."""
    def pub(value: float) -> float | None:
        return value if published else None

    speeds = {m: sweeps[("table", m)].speeds for m in Mode}
    stat, rot, dual, diff = (speeds[m] for m in (Mode.STAT, Mode.ROT, Mode.DUAL, Mode.DIFF))
    stall_stat, stall_dual = _stall_of(sweeps, Mode.STAT), _stall_of(sweeps, Mode.DUAL)
    rows = [
        Comparison(CLAIMS, "dual over stator alone: no-load speed", "%",
                   pub(100.0 * (NO_LOAD_SPEED["dual"] / NO_LOAD_SPEED["stator"] - 1)),
                   100.0 * (dual[0] / stat[0] - 1.0), sweeps[("table", Mode.DUAL)].command),
        Comparison(CLAIMS, "dual over stator alone: max torque", "%",
                   pub(100.0 * (STALL_TORQUE["dual"] / STALL_TORQUE["stator"] - 1)),
                   100.0 * (stall_dual / stall_stat - 1.0) if stall_stat > 0 else math.nan,
                   sweeps[("curve", Mode.DUAL)].command),
        Comparison(CLAIMS, "differential no-load speed (published: 30.2 − 20.1 rpm, the "
                   "single modes' difference v_s − v_r)", "rpm",
                   pub(NO_LOAD_SPEED["stator"] - NO_LOAD_SPEED["rotor"]), diff[0],
                   sweeps[("table", Mode.DIFF)].command),
        Comparison(CLAIMS, "differential over the slower single mode, largest of 0–0.4 N·m "
                   "(the paper: slower than either, below 100 %)", "%", None,
                   max(100.0 * d / min(s, r) if min(s, r) > 0 else math.inf
                       for d, s, r in zip(diff, stat, rot, strict=True)),
                   sweeps[("table", Mode.DIFF)].command),
        Comparison(CLAIMS, "differential speed at 0.4 N·m (the paper: turning)", "rpm", None,
                   diff[-1], sweeps[("table", Mode.DIFF)].command),
        Comparison(CLAIMS, "dual over the sum of the single modes: no load", "%",
                   pub(100.0 * (DUAL[0] / SINGLES_SUM[0] - 1.0)),
                   100.0 * (dual[0] / (stat[0] + rot[0]) - 1.0)),
        Comparison(CLAIMS, "dual over the sum of the single modes: mean of 0–0.4 N·m", "%",
                   pub(100.0 * float(np.mean([d / t - 1.0 for d, t
                                              in zip(DUAL, SINGLES_SUM, strict=True)]))),
                   100.0 * float(np.mean([d / (s + r) - 1.0 for d, s, r
                                          in zip(dual, stat, rot, strict=True)]))),
    ]
    return rows


def comparisons(p: Params, sweeps: dict[tuple[str, Mode], ex.SweepResult], start: Startup
                ) -> list[Comparison]:
    """The report's tables."""
    published = _conditions(p, Mode.STAT).published()

    def pub(value: float) -> float | None:
        return value if published else None

    rows: list[Comparison] = claims(sweeps, published)

    group = f"Operating point ({ex.VPP:g} Vpp, {p.plant.contact.preload_n:g} N)"
    for mode, key in ((Mode.STAT, "stator"), (Mode.ROT, "rotor")):
        res = sweeps[("freq", mode)]
        f_best, n_max = ex.peak(res.x, res.speeds)
        rows.append(Comparison(group, f"best frequency, {MODE_NAMES[mode]}", "Hz",
                               pub(BEST_FREQUENCY_HZ[key]), f_best, res.command))
        rows.append(Comparison(group, f"max speed, {MODE_NAMES[mode]}", "rpm",
                               pub(NO_LOAD_SPEED[key]), n_max, res.command))
    stall_of = {}
    for mode in Mode:
        res = sweeps[("curve", mode)]
        last, _ = ex.stall(res.x, res.speeds)
        stall_of[mode] = last
        key = ex.published_key(mode)
        rows.append(Comparison(group, f"max torque (stall), {MODE_NAMES[mode]}", "N·m",
                               pub(STALL_TORQUE[key]) if key else None, last, res.command))
    dual0 = sweeps[("table", Mode.DUAL)].speeds[0]
    rows.append(Comparison(group, "max speed, dual (no load, 47.5 kHz)", "rpm",
                           pub(NO_LOAD_SPEED["dual"]), dual0,
                           sweeps[("table", Mode.DUAL)].command))

    for mode in Mode:
        res = sweeps[("table", mode)]
        key = ex.published_key(mode)
        table = LOAD_TABLES[mode][2] if key else None
        group = (f"Speed against load, {MODE_NAMES[mode]} "
                 f"({ex.LOAD_FREQ_HZ[mode] / 1e3:g} kHz)")
        for i, (torque, speed) in enumerate(zip(res.x, res.speeds, strict=True)):
            rows.append(Comparison(group, f"speed at {torque:.1f} N·m", "rpm",
                                   pub(table[i]) if table else None, speed, res.command))
        for i, pt in enumerate(res.points):
            published_w = (table[i] * TORQUES[i] / RPM_PER_RAD_S) if table and published \
                else None
            if pt.settings.torque_nm > 0:
                rows.append(Comparison(f"Output power against load, {MODE_NAMES[mode]}",
                                       f"power at {pt.settings.torque_nm:.1f} N·m", "W",
                                       published_w, pt.power_w, res.command))

    res = sweeps[("table", Mode.DIFF)]
    group = (f"Differential drive ({ex.LOAD_FREQ_HZ[Mode.DIFF] / 1e3:g} kHz): speed ripple, "
             "peak to peak over mean")
    for pt in res.points:
        rows.append(Comparison(group, f"ripple at {pt.settings.torque_nm:.1f} N·m", "%", None,
                               pt.ripple_pct, res.command))

    group = "Start-up (stator alone, ideal step drive at its resonance)"
    tau_fit = ex.fitted_tau(start.t_amp_s, start.free_amplitude_m, start.free_final_m)
    rows.append(Comparison(group, "envelope time constant, contact lifted (τ = 2m/c)", "ms",
                           1e3 * start.tau_s, 1e3 * tau_fit))
    rows.append(Comparison(group, "63 % rise of the amplitude, rotor pressed on", "ms", None,
                           1e3 * ex.rise_time(start.t_amp_s, start.amplitude_m)))
    rows.append(Comparison(group, "63 % rise of the rotor speed", "ms", None,
                           1e3 * ex.rise_time(start.t_speed_s, start.speed_rpm)))
    return rows


def figures(p: Params, sweeps: dict[tuple[str, Mode], ex.SweepResult], start: Startup,
            drive: DriveKind) -> dict[str, tuple[Figure, str]]:
    """File name -> (figure, caption)."""
    out: dict[str, tuple[Figure, str]] = {}
    for mode, name in ((Mode.STAT, "stator"), (Mode.ROT, "rotor")):
        res = sweeps[("freq", mode)]
        caption = f"Speed against frequency, {MODE_NAMES[mode]} (no load, 300 Vpp)"
        fig = line_figure(caption, "drive frequency (Hz)", "rotor speed (rpm)",
                          [Series(res.x, res.speeds, "emulator (swept down)")],
                          [freq_overlay(_conditions(p, mode), 0.0)])
        out[f"speed_vs_frequency_{name}.png"] = (fig, caption)
    for mode in Mode:
        curve = sweeps[("curve", mode)]
        cond = _conditions(p, mode)
        freq = ex.LOAD_FREQ_HZ[mode]
        caption = (f"Speed against load torque, {MODE_NAMES[mode]} "
                   f"({freq / 1e3:g} kHz, 300 Vpp)")
        fig = line_figure(caption, "load torque (N·m)", "rotor speed (rpm)",
                          [Series(curve.x, curve.speeds, "emulator")],
                          [load_overlay(cond, freq)])
        out[f"load_curve_{mode.value.lower()}.png"] = (fig, caption)
    modes = list(Mode)
    caption = "Speed against load torque, every mode"
    fig = line_figure(caption, "load torque (N·m)", "rotor speed (rpm)",
                      [Series(sweeps[("curve", m)].x, sweeps[("curve", m)].speeds,
                              f"emulator, {MODE_NAMES[m]}") for m in modes],
                      [load_overlay(_conditions(p, m), ex.LOAD_FREQ_HZ[m]) for m in modes])
    out["load_curves.png"] = (fig, caption)
    caption = "Output power and efficiency against load torque"
    power = [Series(sweeps[("curve", m)].x, [pt.power_w for pt in sweeps[("curve", m)].points],
                    f"emulator, {MODE_NAMES[m]}") for m in modes]
    eff = [Series(sweeps[("curve", m)].x, [pt.efficiency for pt in sweeps[("curve", m)].points],
                  MODE_NAMES[m]) for m in modes]
    source = "12 V supply" if drive is DriveKind.CHAIN else "piezo electrical power"
    fig = power_figure(caption, power, eff,
                       [power_overlay(_conditions(p, m), ex.LOAD_FREQ_HZ[m]) for m in modes],
                       f"efficiency, output / {source} (%)")
    out["power_vs_torque.png"] = (fig, caption)
    caption = "Start-up from rest: vibration amplitude and rotor speed"
    out["startup.png"] = (startup_figure(caption, start), caption)
    diff = sweeps[("curve", Mode.DIFF)]
    caption = (f"Differential drive ({ex.LOAD_FREQ_HZ[Mode.DIFF] / 1e3:g} kHz): speed and "
               "speed ripple against load torque")
    singles = [Series(sweeps[("curve", m)].x, sweeps[("curve", m)].speeds,
                      f"emulator, {MODE_NAMES[m]} ({ex.LOAD_FREQ_HZ[m] / 1e3:g} kHz)")
               for m in (Mode.STAT, Mode.ROT)]
    fig = stacked_figure(caption, "load torque (N·m)", [
        ("rotor speed (rpm)", Panel("", [Series(diff.x, diff.speeds, "emulator, differential"),
                                         *singles])),
        ("speed ripple, peak to peak (%)", Panel("speed ripple", [
            Series(diff.x, [pt.ripple_pct for pt in diff.points], "emulator, differential")])),
    ])
    out["differential_speed_ripple.png"] = (fig, caption)
    return out


def write_report(directory: Path, p: Params, plan: ex.Plan, quiet: bool = True,
                 params_label: str = "the published motor", point: Params | None = None
                 ) -> Report:
    """Run everything and write the figures, ``report.md`` and ``report.json`` to ``directory``.

    ``point`` is the point-contact model's set for the side-by-side section (default: the
    shipped one, :func:`usmdrive.report.contact_models.point_contact_params`).
    """
    point = contact_models.point_contact_params() if point is None else point
    sweeps, start, point_sweeps, point_start = run_experiments(p, plan, quiet, point)
    assert point_start is not None
    published = _conditions(p, Mode.STAT).published()
    rows = comparisons(p, sweeps, start)
    rows += contact_models.rows(point_sweeps, point_start,
                                published and _conditions(point, Mode.STAT).published())
    figs = figures(p, sweeps, start, plan.drive)
    figs.update(contact_models.figures(p, sweeps, start, point_sweeps, point_start))
    links = []
    for name, (fig, caption) in figs.items():
        save(fig, directory / name)
        links.append(FigureLink(name, caption))
    drive = "through the power chain (firmware, PWM, bridges, matching network)" \
        if plan.drive is DriveKind.CHAIN else "with ideal sinusoidal voltages at the piezo groups"
    intro = [
        "The experiments of Dong & Xu, *Performance Analysis and Experimental Research of a "
        "Dual-Vibrator Traveling Wave Ultrasonic Motor*, Micromachines 14 (2023) 1610, run "
        f"on the emulator ({params_label}), drive {drive}.",
        "",
        "Each load or frequency point is steady running reached in simulated time (one motor "
        "moved through the sweep's points in order, as on the bench). *published* is the "
        "paper's value; *difference* is emulator − published. Output powers marked published "
        "are T·ω of the paper's load table (the paper gives speeds).",
    ]
    notes = []
    if not _conditions(p, Mode.STAT).published():
        notes.append(f"The parameter set's preload is {p.plant.contact.preload_n:g} N, not the "
                     f"paper's {PRELOAD_N:g} N: no published values are shown.")
    notes.append("Stall torque: the largest load of the load-curve sweep at which the motor "
                 "still turns (the sweep's torque step is its resolution).")
    notes.append("Best frequency: vertex of the parabola through the fastest point of the "
                 "downward frequency sweep and its two neighbours.")
    notes.append("Point contact: the shipped point-contact set "
                 f"(`{contact_models.POINT_SET}`, fitted by `tools/calibrate.py --params` to "
                 "the same targets as the published set), whatever the parameter set of the "
                 "rest of the report.")
    notes.append("Ripple: peak-to-peak speed over mean speed at steady state, over whole "
                 "ripple periods (π/n of rotor angle) spanning at least the settling window.")
    notes.append("Start-up: the plant alone, an ideal step of the drive at the stator's "
                 "resonance (no soft start). τ = 2m/c uses the stator mode's modal mass and "
                 "damping; the emulator's τ is fitted to its amplitude with the contact lifted "
                 f"(preload {ex.LIFTED_PRELOAD_N:g} N).")
    commands = [r.command for r in (*sweeps.values(), *point_sweeps.values())]
    (directory / "report.md").write_text(
        markdown("Dong & Xu 2023 on the emulator", intro, rows, links, commands, notes,
                 lead=CLAIMS),
        encoding="utf-8")
    write_json(directory / "report.json",
               {"drive": plan.drive.value, "params": params_label}, rows, links)
    return Report(tuple(rows), {n: f for n, (f, _) in figs.items()}, sweeps, start,
                  point_sweeps, point_start)
