"""Figures of sweeps and of the report, drawn with matplotlib's Agg canvas.

Each function returns a :class:`matplotlib.figure.Figure` (no pyplot, so no global
figure state and no display needed); :func:`save` writes it as PNG. Axes carry their
quantity and unit; published points are drawn as black markers over the emulator's
lines.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from usmdrive.report.published import Overlay

#: figure size, inches, and resolution, dots per inch
SIZE = (7.0, 4.5)
DPI = 110
PUBLISHED_STYLE = {"color": "black", "marker": "o", "linestyle": "none", "markersize": 6,
                   "markerfacecolor": "white", "markeredgewidth": 1.5}


@dataclass(frozen=True)
class Series:
    """One emulator curve.

    Attributes
    ----------
    x, y : sequence of float
        The points.
    label : str
        Legend text.
    """

    x: Sequence[float]
    y: Sequence[float]
    label: str


def _figure(rows: int = 1, height: float = SIZE[1]) -> tuple[Figure, list]:
    fig = Figure(figsize=(SIZE[0], height), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(rows, 1, i + 1) for i in range(rows)]
    return fig, axes


def _overlay(ax, overlays: Sequence[Overlay | None]) -> None:
    markers = ("o", "s", "^", "D")
    for k, ov in enumerate(o for o in overlays if o is not None):
        style = dict(PUBLISHED_STYLE, marker=markers[k % len(markers)])
        ax.plot(ov.x, ov.y, label=ov.label, **style)


def line_figure(
    title: str,
    xlabel: str,
    ylabel: str,
    series: Sequence[Series],
    overlays: Sequence[Overlay | None] = (),
    legend_title: str | None = None,
) -> Figure:
    """Emulator curves with published points over them."""
    fig, (ax,) = _figure()
    colors = _colors(len(series))
    for s, c in zip(series, colors, strict=True):
        ax.plot(s.x, s.y, "-", color=c, marker="." if len(s.x) < 60 else None, label=s.label)
    _overlay(ax, overlays)
    ax.set_title(title)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    entries = len(series) + sum(o is not None for o in overlays)
    if entries > 3:  # beside the axes, where it hides no curve
        fig.set_figwidth(SIZE[0] + 2.5)
        ax.legend(title=legend_title, fontsize="small", loc="upper left",
                  bbox_to_anchor=(1.01, 1.0))
    elif entries:
        ax.legend(title=legend_title, fontsize="small")
    return fig


@dataclass(frozen=True)
class Panel:
    """One panel of a faceted figure: its title, curves and published points."""

    title: str
    series: Sequence[Series]
    overlays: Sequence[Overlay | None] = ()


def facet_figure(title: str, xlabel: str, ylabel: str, panels: Sequence[Panel],
                 legend_title: str | None = None) -> Figure:
    """Panels side by side (three a row) sharing axes, curves coloured alike in each."""
    if len(panels) == 1:
        only = panels[0]
        return line_figure(title, xlabel, ylabel, only.series, only.overlays, legend_title)
    cols = min(3, len(panels))
    rows = -(-len(panels) // cols)
    fig = Figure(figsize=(3.4 * cols + 2.5, 2.8 * rows + 0.6), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, sharex=True, sharey=True, squeeze=False).ravel()
    colors = _colors(max(len(p.series) for p in panels))
    for ax, panel in zip(axes, panels, strict=False):
        for s, c in zip(panel.series, colors, strict=False):
            ax.plot(s.x, s.y, "-", color=c, marker="." if len(s.x) < 30 else None,
                    label=s.label)
        _overlay(ax, panel.overlays)
        ax.set_title(panel.title, fontsize="small")
        ax.grid(True, alpha=0.3)
    for ax in axes[len(panels):]:
        ax.set_visible(False)
    for col in range(cols):  # the lowest panel of each column carries the x axis
        lowest = axes[max(i for i in range(col, len(panels), cols))]
        lowest.set_xlabel(xlabel)
        lowest.xaxis.set_tick_params(labelbottom=True)
    for ax in axes[::cols]:
        ax.set_ylabel(ylabel)
    handles: dict[str, object] = {}
    for ax in axes[: len(panels)]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            handles.setdefault(lab, h)
    fig.legend(list(handles.values()), list(handles), loc="outside right upper",
               title=legend_title, fontsize="small")
    fig.suptitle(title)
    return fig


def _colors(n: int) -> list:
    from matplotlib import colormaps

    if n <= 10:
        return [colormaps["tab10"](i) for i in range(n)]
    return [colormaps["viridis"](v) for v in np.linspace(0.0, 0.9, n)]


def power_figure(title: str, series_power: Sequence[Series], series_eff: Sequence[Series],
                 overlays: Sequence[Overlay | None] = (),
                 efficiency_label: str = "efficiency (%)") -> Figure:
    """Output power and efficiency against load torque, one panel each."""
    fig, (top, bottom) = _figure(2, 6.5)
    fig.set_figwidth(SIZE[0] + 2.5)  # room for the legend beside the panels
    colors = _colors(len(series_power))
    for s, c in zip(series_power, colors, strict=True):
        top.plot(s.x, s.y, "-", color=c, label=s.label)
    _overlay(top, overlays)
    top.set_title(title)
    top.set_xlabel("load torque (N·m)")
    top.set_ylabel("output power (W)")
    top.grid(True, alpha=0.3)
    top.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    for s, c in zip(series_eff, colors, strict=True):
        bottom.plot(s.x, 100.0 * np.asarray(s.y, dtype=float), "-", color=c, label=s.label)
    bottom.set_xlabel("load torque (N·m)")
    bottom.set_ylabel(efficiency_label)
    bottom.grid(True, alpha=0.3)
    return fig


def stacked_figure(title: str, xlabel: str, panels: Sequence[tuple[str, Panel]]) -> Figure:
    """Panels one above the other sharing the x axis: (y label, panel) each, the title
    of the first panel the figure's."""
    fig, axes = _figure(len(panels), 3.2 * len(panels) + 0.6)
    fig.set_figwidth(SIZE[0] + 2.5)  # room for the legends beside the panels
    for k, (ax, (ylabel, panel)) in enumerate(zip(axes, panels, strict=True)):
        colors = _colors(len(panel.series))
        for s, c in zip(panel.series, colors, strict=True):
            ax.plot(s.x, s.y, "-", color=c, marker="." if len(s.x) < 60 else None,
                    label=s.label)
        _overlay(ax, panel.overlays)
        ax.set_title(title if k == 0 else panel.title, fontsize=None if k == 0 else "small")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if panel.series or any(o is not None for o in panel.overlays):
            ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.01, 1.0))
    return fig


@dataclass(frozen=True)
class Startup:
    """A start-up transient from rest.

    Attributes
    ----------
    t_amp_s : sequence of float
        Times of the amplitude samples, s.
    amplitude_m : sequence of float
        Stator traveling-wave amplitude with the rotor pressed on, m.
    free_amplitude_m : sequence of float
        The same with the contact lifted, m.
    free_final_m : float
        Final amplitude of the free vibration, m.
    tau_s : float
        τ = 2m/c of the stator mode, s.
    t_speed_s : sequence of float
        Times of the speed samples, s.
    speed_rpm : sequence of float
        Rotor speed, rpm.
    preload_n : float
        Preload of the run with the rotor pressed on, N.
    """

    t_amp_s: Sequence[float]
    amplitude_m: Sequence[float]
    free_amplitude_m: Sequence[float]
    free_final_m: float
    tau_s: float
    t_speed_s: Sequence[float]
    speed_rpm: Sequence[float]
    preload_n: float


def startup_figure(title: str, run: Startup) -> Figure:
    """Vibration amplitude (with the 1 − exp(−t/τ) envelope, τ marked) and speed against time."""
    fig, (top, bottom) = _figure(2, 7.0)
    t_ms = 1e3 * np.asarray(run.t_amp_s)
    # wide and pale: the envelope drawn over it must be seen to coincide
    top.plot(t_ms, 1e6 * np.asarray(run.free_amplitude_m), "-", color="tab:blue", linewidth=4,
             alpha=0.45, label="stator amplitude, contact lifted")
    top.plot(t_ms, 1e6 * np.asarray(run.amplitude_m), "-", color="tab:orange",
             label=f"stator amplitude, rotor pressed on ({run.preload_n:g} N)")
    envelope = run.free_final_m * (1.0 - np.exp(-np.asarray(run.t_amp_s) / run.tau_s))
    top.plot(t_ms, 1e6 * envelope, "--", color="black",
             label=r"$A\,(1-e^{-t/\tau})$, $\tau = 2m/c$")
    tau_ms = 1e3 * run.tau_s
    top.axvline(tau_ms, color="grey", linestyle=":")
    top.annotate(f"τ = 2m/c = {tau_ms:.3f} ms", xy=(tau_ms, 1e6 * run.free_final_m * 0.632),
                 xytext=(tau_ms * 1.6, 1e6 * run.free_final_m * 0.35),
                 arrowprops={"arrowstyle": "->", "color": "grey"}, fontsize="small")
    top.plot([tau_ms], [1e6 * run.free_final_m * (1 - np.exp(-1.0))], "o", color="grey")
    top.set_title(title)
    top.set_xlabel("time (ms)")
    top.set_ylabel("vibration amplitude (µm)")
    top.grid(True, alpha=0.3)
    top.legend(fontsize="small", loc="lower right")
    bottom.plot(1e3 * np.asarray(run.t_speed_s), run.speed_rpm, "-", color="tab:orange")
    bottom.set_xlabel("time (ms)")
    bottom.set_ylabel("rotor speed (rpm)")
    bottom.grid(True, alpha=0.3)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` as PNG to ``path``."""
    fig.savefig(path, format="png")
    return path
