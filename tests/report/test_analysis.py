"""Peak, stall and rise-time finding, and the published overlays of sweep plots."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive.modes import Direction, Mode
from usmdrive.report.experiments import fitted_tau, peak, rise_time, stall
from usmdrive.report.published import Conditions, freq_overlay, load_overlay, power_overlay
from usmdrive.report.sweep_plot import sweep_figure
from usmdrive.sweep import Settings, Sweep


def test_peak_is_the_vertex_of_a_parabola() -> None:
    f = np.arange(47000.0, 48001.0, 100.0)
    speed = 30.0 - 1e-5 * (f - 47537.0) ** 2
    f_best, n_best = peak(f, speed)
    assert_allclose(f_best, 47537.0, rtol=1e-12)
    assert_allclose(n_best, 30.0, rtol=1e-12)
    assert peak([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == (3.0, 3.0)  # at the edge


def test_stall_brackets_the_last_turning_load() -> None:
    assert stall([0.0, 0.1, 0.2, 0.3], [30.0, 20.0, 0.0, 0.0]) == (0.1, 0.2)
    assert stall([0.0, 0.1], [30.0, 20.0]) == (0.1, math.inf)


def test_tau_and_rise_time_of_an_exact_exponential() -> None:
    t = np.linspace(1e-5, 3e-3, 300)
    a = 2.0 * (1 - np.exp(-t / 4e-4))
    assert_allclose(fitted_tau(t, a, 2.0), 4e-4, rtol=1e-9)
    assert_allclose(rise_time(t, 1 - np.exp(-t / 4e-4)), 4e-4, rtol=2e-3)


def test_overlays_only_under_the_papers_conditions() -> None:
    paper = Conditions(Mode.STAT, 300.0, 150.0)
    assert load_overlay(paper, 47500.0).y == (30.2, 29.5, 26.5, 24.8, 22.4)
    assert load_overlay(paper, 47000.0) is None
    assert load_overlay(Conditions(Mode.STAT, 250.0, 150.0), 47500.0) is None
    assert load_overlay(Conditions(Mode.STAT, 300.0, 120.0), 47500.0) is None
    assert load_overlay(Conditions(Mode.STAT, 300.0, 150.0, Direction.REV), 47500.0) is None
    assert load_overlay(Conditions(Mode.DUAL, 300.0, 150.0, phase_default=False),
                        47500.0) is None
    assert load_overlay(Conditions(Mode.ROT, 300.0, 150.0, phase_default=False),
                        48000.0) is not None  # φ means nothing to a single vibrator
    assert load_overlay(Conditions(Mode.DIFF, 300.0, 150.0), 47500.0) is None
    assert freq_overlay(Conditions(Mode.ROT, 300.0, 150.0), 0.0).x == (48000.0,)
    assert freq_overlay(Conditions(Mode.ROT, 300.0, 150.0), 0.1) is None
    power = power_overlay(paper, 47500.0)
    assert_allclose(power.y[2], 0.2 * 26.5 * 2 * math.pi / 60, rtol=1e-12)


@pytest.mark.parametrize(("vpp", "overlaid"), [(300.0, True), (250.0, False)])
def test_sweep_plot_overlays_the_paper_when_the_sweep_repeats_it(published, vpp,
                                                                 overlaid) -> None:
    points = Sweep(published.plant).run(
        [Settings(Mode.STAT, 47500.0, vpp, 0.0, t) for t in (0.0, 0.2)])
    (ax,) = sweep_figure("load", points, published, phase_default=True).axes
    assert ax.get_xlabel() == "load torque (N·m)"
    assert ax.get_ylabel() == "rotor speed (rpm)"
    lines = {ln.get_label(): ln for ln in ax.get_lines()}
    assert list(lines["emulator"].get_ydata()) == [p.speed_rpm for p in points]
    assert ("Dong & Xu 2023 (stator)" in lines) is overlaid
