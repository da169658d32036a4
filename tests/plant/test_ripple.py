"""The speed ripple: the sweep's ``ripple_pct`` and the velocimeter's reading."""

from __future__ import annotations

import math

import numpy as np
import pytest

from usmdrive import params
from usmdrive.firmware_model.speed_ripple import SpeedRipple
from usmdrive.modes import Mode
from usmdrive.plant import RPM_PER_RAD_S, Motor
from usmdrive.sweep import Settings, Sweep, default_phase, ripple_period_s


@pytest.fixture(scope="module")
def plant():
    return params.load().plant


def test_the_differential_drive_ripples_once_every_pi_over_n_of_rotor_angle(plant) -> None:
    phase = default_phase(plant, Mode.DIFF, 47500.0)
    settings = Settings(Mode.DIFF, 47500.0, 300.0, phase, 0.1)
    sweep = Sweep(plant)
    (point,) = sweep.run([settings])
    assert point.ripple_pct > 1.0  # ten times the most a single wave shows (below)
    # the same measure by hand over two whole ripple periods, sampled finely
    motor: Motor = sweep.motor
    drive = settings.drive()
    period = ripple_period_s(point.speed_rpm / RPM_PER_RAD_S, plant.contact.wave_number)
    speeds = []
    for _ in range(400):
        motor.advance(2 * period / 400, drive)
        speeds.append(motor.x[8])
    by_hand = 100 * (max(speeds) - min(speeds)) / np.mean(speeds)
    assert math.isclose(point.ripple_pct, by_hand, rel_tol=0.05)


def test_a_single_traveling_wave_does_not_ripple(plant) -> None:
    (stat,) = Sweep(plant).run([Settings(Mode.STAT, 47500.0, 300.0, 0.0, 0.1)])
    phase = default_phase(plant, Mode.DUAL, 47500.0)
    (dual,) = Sweep(plant).run([Settings(Mode.DUAL, 47500.0, 300.0, phase, 0.1)])
    assert 0.0 <= stat.ripple_pct < 0.1
    assert 0.0 <= dual.ripple_pct < 0.1


def test_a_stalled_rotor_has_no_ripple(plant) -> None:
    (point,) = Sweep(plant).run([Settings(Mode.STAT, 47500.0, 300.0, 0.0, 1.5)])
    assert point.speed_rpm == 0.0
    assert point.ripple_pct == 0.0


def test_the_velocimeter_ripple_spans_the_last_second() -> None:
    ripple = SpeedRipple(1.0)
    assert ripple.ripple_pct() == 0.0
    for k in range(200):  # 10 +- 1 rpm for 2 s
        ripple.record(0.01 * k, 10.0 + (1.0 if k % 2 else -1.0))
    # the last second holds 101 readings, one more at 11 than at 9
    assert ripple.ripple_pct() == pytest.approx(100 * 2 / (10 + 1 / 101), rel=1e-9)
    for k in range(200, 360):  # then a steady 10 rpm for 1.6 s
        ripple.record(0.01 * k, 10.0)
    assert ripple.ripple_pct() == 0.0  # the ripple left the window
    ripple.record(0.0, 5.0)  # time went back (a reset): only the new reading
    assert ripple.ripple_pct() == 0.0
