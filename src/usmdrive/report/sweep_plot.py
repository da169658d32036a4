"""``usmdrive sweep … --plot``: the figure of one sweep or grid.

A load or frequency sweep under the paper's conditions (see
:mod:`usmdrive.report.published`) gets the published points over it.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from pathlib import Path

from matplotlib.figure import Figure

from usmdrive.errors import UsageError
from usmdrive.grid import Axis, GridSpec
from usmdrive.params import Params
from usmdrive.report.figures import Panel, Series, facet_figure, line_figure, save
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
#: most panels and lines per panel a grid figure draws
MAX_PANELS = 12
MAX_LINES = 12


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


def _split(spec: GridSpec) -> tuple[list[Axis], Axis | None, Axis]:
    """(panel axes, line axis, x axis): x the last axis, a line per value of the one before
    it, a panel per combination of the rest."""
    x_axis = spec.axes[-1]
    if len(spec.axes) == 1:
        return [], None, x_axis
    return list(spec.axes[:-2]), spec.axes[-2], x_axis


def check_grid_plot(spec: GridSpec) -> None:
    """Refuse (before anything runs) a grid with too many panels or lines to draw."""
    panel_axes, line_axis, _ = _split(spec)
    panels = math.prod(len(a.values) for a in panel_axes)
    lines = len(line_axis.values) if line_axis is not None else 1
    if panels > MAX_PANELS or lines > MAX_LINES:
        raise UsageError(f"--plot: the grid makes {panels} panels of {lines} lines (at most "
                         f"{MAX_PANELS} of {MAX_LINES}); plot a slice of it")


def _short(axis: Axis, value: float) -> str:
    return f"{axis.name.rsplit('.', 1)[-1]}={value:g}"


def grid_figure(spec: GridSpec, rows: Sequence[Mapping[str, float]]) -> Figure:
    """Speed against the grid's last axis: a line per value of the axis before it, a panel
    per combination of the others."""
    check_grid_plot(spec)
    panel_axes, line_axis, x_axis = _split(spec)
    line_values = line_axis.values if line_axis is not None else (None,)
    curves: dict[tuple, dict[object, list[tuple[float, float]]]] = {}
    for combo in itertools.product(*(a.values for a in panel_axes)):
        curves[tuple(float(c) for c in combo)] = {
            (float(v) if v is not None else None): [] for v in line_values}
    for row in rows:
        key = tuple(row[a.name] for a in panel_axes)
        line = row[line_axis.name] if line_axis is not None else None
        curves[key][line].append((row[x_axis.name], row["speed_rpm"]))
    panels = []
    for key, lines in curves.items():
        series = []
        overlays: list[Overlay | None] = []
        for line, pts in lines.items():
            pts.sort()
            label = _short(line_axis, line) if line_axis is not None else "emulator"
            series.append(Series([q[0] for q in pts], [q[1] for q in pts], label))
            coords = dict(zip((a.name for a in panel_axes), key, strict=True))
            if line_axis is not None:
                coords[line_axis.name] = line
            overlay = _grid_overlay(spec, coords)
            if overlay is not None and not overlays:
                overlays.append(overlay)
        title = ", ".join(_short(a, v) for a, v in zip(panel_axes, key, strict=True))
        panels.append(Panel(title, series, overlays))
    fixed = ", ".join(f"{k}={v:g}" for k, v in spec.fixed.items() if v is not None)
    title = f"{spec.mode.value} grid, each point from rest" + (f" ({fixed})" if fixed else "")
    return facet_figure(title, _label(x_axis.name), LABELS["speed_rpm"], panels)


def _grid_overlay(spec: GridSpec, coords: Mapping[str, float]) -> Overlay | None:
    """The published load points, if the line at ``coords`` is the paper's load sweep."""
    if spec.axes[-1].name != "torque_nm":
        return None
    if any(n not in ("freq_hz", "vpp", "plant.contact.preload_n") for n in coords):
        return None
    freq = coords.get("freq_hz", spec.fixed.get("freq_hz"))
    vpp = coords.get("vpp", spec.fixed.get("vpp"))
    preload = coords.get("plant.contact.preload_n", spec.base.plant.contact.preload_n)
    if freq is None or vpp is None:
        return None
    phase_default = "phase_deg" in spec.fixed and spec.fixed["phase_deg"] is None
    overlay = load_overlay(Conditions(spec.mode, vpp, preload, spec.direction, phase_default),
                           freq)
    if overlay is None:
        return None
    return Overlay(overlay.x, overlay.y, f"{overlay.label} at {freq:g} Hz, {preload:g} N")


def plot_grid(spec: GridSpec, rows: Sequence[Mapping[str, float]], path: Path) -> Path:
    """Draw :func:`grid_figure` to ``path`` (PNG)."""
    return save(grid_figure(spec, rows), path)
