"""The two contact models side by side: Dong & Xu's distributed contact (the shipped
set) and Mashimo & Terashima's point contact, each with its own fitted parameter set.

The point-contact set is shipped next to the published motor's
(``usmdrive/data/point_contact_motor.toml``, fitted by ``tools/calibrate.py --params``
to the same targets). Its load sweeps and start-up are the ones the report runs for the
distributed model, so the two are compared point for point against the paper.
"""

from __future__ import annotations

from collections.abc import Callable
from importlib import resources
from pathlib import Path

from matplotlib.figure import Figure

from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.params import Params
from usmdrive.plant.published import STALL_TORQUE
from usmdrive.report import experiments as ex
from usmdrive.report.figures import Panel, Series, Startup, facet_figure, stacked_figure
from usmdrive.report.page import Comparison
from usmdrive.report.published import LOAD_TABLES, Conditions, load_overlay
from usmdrive.sweep import Point

#: file of the point-contact model's fitted set in ``usmdrive.data``
POINT_SET = "point_contact_motor.toml"
#: the same file as a ``--params`` argument from the source tree
POINT_SET_IN_SOURCE = f"src/usmdrive/data/{POINT_SET}"
#: table group of the point-contact rows
GROUP = "Point contact (Mashimo & Terashima), its own fitted set"

Sweeps = dict[tuple[str, Mode], ex.SweepResult]


def point_set_path() -> Path:
    """The shipped point-contact parameter file."""
    return Path(str(resources.files("usmdrive.data").joinpath(POINT_SET)))


def point_contact_params() -> Params:
    """The point-contact model's fitted set (overlaid on the published motor)."""
    return params.load(point_set_path())


def load_sweeps(plan: ex.Plan) -> list[ex.SweepDef]:
    """The plan's load sweeps (table and curve of every mode): what the comparison runs."""
    return [s for s in plan.sweeps() if s.kind != "freq"]


def run(
    p: Params, plan: ex.Plan, on_point: Callable[[Point], None] | None = None
) -> tuple[Sweeps, Startup]:
    """The load sweeps and the start-up under the parameter set ``p``."""
    out = {}
    for sweep in load_sweeps(plan):
        res = ex.run_sweep(p, sweep, plan.drive, on_point)
        out[(sweep.kind, sweep.mode)] = ex.SweepResult(
            sweep, f"{res.command} --params {POINT_SET_IN_SOURCE}", res.points
        )
    return out, ex.startup(p)


def rows(point: Sweeps, start: Startup, published: bool) -> list[Comparison]:
    """The point-contact model's speeds and stall torques against the paper's."""
    out = []
    for mode in Mode:
        res = point[("table", mode)]
        entry = LOAD_TABLES.get(mode)
        name = ex.MODE_NAMES[mode]
        for i, (torque, speed) in enumerate(zip(res.x, res.speeds, strict=True)):
            pub = entry[2][i] if entry and published else None
            out.append(
                Comparison(
                    GROUP, f"{name}: speed at {torque:.1f} N·m", "rpm", pub, speed, res.command
                )
            )
        curve = point[("curve", mode)]
        key = ex.published_key(mode)
        pub_stall = STALL_TORQUE[key] if key and published else None
        out.append(
            Comparison(
                GROUP,
                f"{name}: max torque (stall)",
                "N·m",
                pub_stall,
                ex.stall(curve.x, curve.speeds)[0],
                curve.command,
            )
        )
    out.append(
        Comparison(
            GROUP,
            "start-up: 63 % rise of the rotor speed",
            "ms",
            None,
            1e3 * ex.rise_time(start.t_speed_s, start.speed_rpm),
        )
    )
    return out


def figures(
    p: Params, distributed: Sweeps, start: Startup, point: Sweeps, point_start: Startup
) -> dict[str, tuple[Figure, str]]:
    """Load curves of every mode and the start-up under both models: file -> (figure,
    caption)."""
    panels = []
    for mode in Mode:
        freq = ex.LOAD_FREQ_HZ[mode]
        cond = Conditions(mode, ex.VPP, p.plant.contact.preload_n)
        panels.append(
            Panel(
                f"{ex.MODE_NAMES[mode]} ({freq / 1e3:g} kHz)",
                [
                    Series(
                        distributed[("curve", mode)].x,
                        distributed[("curve", mode)].speeds,
                        "distributed contact (Dong & Xu)",
                    ),
                    Series(
                        point[("curve", mode)].x,
                        point[("curve", mode)].speeds,
                        "point contact (Mashimo & Terashima)",
                    ),
                ],
                [load_overlay(cond, freq)],
            )
        )
    caption = "Speed against load torque under both contact models, each with its own fit"
    out = {
        "contact_models_load.png": (
            facet_figure(caption, "load torque (N·m)", "rotor speed (rpm)", panels),
            caption,
        )
    }
    runs = (("distributed contact", start), ("point contact", point_start))
    caption = "Start-up from rest under both contact models (stator alone, ideal step drive)"
    fig = stacked_figure(
        caption,
        "time (ms)",
        [
            (
                "vibration amplitude (µm)",
                Panel(
                    "",
                    [
                        Series(
                            [1e3 * t for t in run.t_amp_s],
                            [1e6 * a for a in run.amplitude_m],
                            label,
                        )
                        for label, run in runs
                    ],
                ),
            ),
            (
                "rotor speed (rpm)",
                Panel(
                    "rotor speed",
                    [
                        Series([1e3 * t for t in run.t_speed_s], list(run.speed_rpm), label)
                        for label, run in runs
                    ],
                ),
            ),
        ],
    )
    out["contact_models_startup.png"] = (fig, caption)
    return out
