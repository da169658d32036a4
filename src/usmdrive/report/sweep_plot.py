"""``usmdrive sweep … --plot``: the figure of one sweep or grid.

A load or frequency sweep under the paper's conditions (see
:mod:`usmdrive.report.published`) gets the published points over it.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.figure import Figure

from usmdrive.errors import UsageError
from usmdrive.grid import GridSpec
from usmdrive.params import Params
from usmdrive.report.figures import Series, line_figure, save
from usmdrive.report.published import Conditions, Overlay, freq_overlay, load_overlay
from usmdrive.sweep import Point

#: column -> axis label with its unit
LABELS = {
    "torque_nm": "load torque (N·m)",
    "freq_hz": "drive frequency (Hz)",
    "phase_deg": "phase φ of the rotor signals (deg)",
    "vpp": "drive amplitude (Vpp)",
    "speed_rpm": "rotor speed (rpm)",
    "power_w": "output power (W)",
}
#: swept kind -> column of its x axis
KIND_X = {"load": "torque_nm", "freq": "freq_hz", "phase": "phase_deg"}
#: most lines a grid figure draws
MAX_LINES = 40


def _label(column: str) -> str:
    if column in LABELS:
        return LABELS[column]
    return column  # a parameter: its dotted name, unit in 'usmdrive params'


def sweep_figure(kind: str, points: Sequence[Point], p: Params, phase_default: bool) -> Figure:
    """Speed against the swept setting, published points overlaid where they apply."""
    first = points[0].settings
    cond = Conditions(first.mode, first.vpp, p.plant.contact.preload_n, first.direction,
                      phase_default)
    column = KIND_X[kind]
    x = [getattr(pt.settings, column) for pt in points]
    y = [pt.speed_rpm for pt in points]
    overlay: Overlay | None = None
    if kind == "load":
        overlay = load_overlay(cond, first.freq_hz)
        detail = f"{first.freq_hz:g} Hz"
    elif kind == "freq":
        overlay = freq_overlay(cond, first.torque_nm)
        detail = f"{first.torque_nm:g} N·m"
    else:
        detail = f"{first.freq_hz:g} Hz, {first.torque_nm:g} N·m"
    title = f"{first.mode.value}: speed against {_label(column).split(' (')[0]} " \
            f"({first.vpp:g} Vpp, {detail})"
    return line_figure(title, _label(column), LABELS["speed_rpm"],
                       [Series(x, y, "emulator")], [overlay])


def plot_sweep(kind: str, points: Sequence[Point], p: Params, phase_default: bool,
               path: Path) -> Path:
    """Draw :func:`sweep_figure` to ``path`` (PNG)."""
    return save(sweep_figure(kind, points, p, phase_default), path)


def check_grid_plot(spec: GridSpec) -> None:
    """Refuse (before anything runs) a grid with too many lines to draw."""
    lines = 1
    for a in spec.axes[:-1]:
        lines *= len(a.values)
    if lines > MAX_LINES:
        raise UsageError(f"--plot: the grid makes {lines} lines (at most {MAX_LINES}); "
                         "plot a slice of it")


def grid_figure(spec: GridSpec, rows: Sequence[Mapping[str, float]]) -> Figure:
    """Speed against the grid's last axis, one line per combination of the other axes."""
    check_grid_plot(spec)
    x_axis = spec.axes[-1]
    others = spec.axes[:-1]
    combos = list(itertools.product(*(a.values for a in others)))
    lines: dict[tuple[float, ...], list[tuple[float, float]]] = {
        tuple(float(c) for c in combo): [] for combo in combos
    }
    for row in rows:
        key = tuple(row[a.name] for a in others)
        lines[key].append((row[x_axis.name], row["speed_rpm"]))
    series = []
    for key, pts in lines.items():
        pts.sort()
        label = ", ".join(f"{a.name.rsplit('.', 1)[-1]}={v:g}"
                          for a, v in zip(others, key, strict=True)) or "emulator"
        series.append(Series([q[0] for q in pts], [q[1] for q in pts], label))
    fixed = ", ".join(f"{k}={v:g}" for k, v in spec.fixed.items() if v is not None)
    title = f"{spec.mode.value} grid, each point from rest" + (f" ({fixed})" if fixed else "")
    overlays = _grid_overlays(spec, lines)
    return line_figure(title, _label(x_axis.name), LABELS["speed_rpm"], series, overlays)


def _grid_overlays(spec: GridSpec,
                   lines: Mapping[tuple[float, ...], object]) -> list[Overlay | None]:
    """The published load points, if some line of the grid is the paper's load sweep."""
    if spec.axes[-1].name != "torque_nm":
        return []
    names = [a.name for a in spec.axes[:-1]]
    for key in lines:
        values = dict(zip(names, key, strict=True))
        freq = values.get("freq_hz", spec.fixed.get("freq_hz"))
        vpp = values.get("vpp", spec.fixed.get("vpp"))
        preload = values.get("plant.contact.preload_n", spec.base.plant.contact.preload_n)
        others_fixed = all(n in ("freq_hz", "vpp", "plant.contact.preload_n") for n in names)
        if freq is None or vpp is None or not others_fixed:
            continue
        cond = Conditions(spec.mode, vpp, preload, spec.direction,
                          spec.fixed.get("phase_deg", 0) is None and "phase_deg" not in names)
        overlay = load_overlay(cond, freq)
        if overlay is not None:
            where = f" at {freq:g} Hz, {preload:g} N, {vpp:g} Vpp"
            return [Overlay(overlay.x, overlay.y, overlay.label + where)]
    return []


def plot_grid(spec: GridSpec, rows: Sequence[Mapping[str, float]], path: Path) -> Path:
    """Draw :func:`grid_figure` to ``path`` (PNG)."""
    return save(grid_figure(spec, rows), path)
