"""The published figures (Dong & Xu 2023), checked through the time-domain sweep.

Every number comes from integrating the plant in time (:class:`usmdrive.sweep.Sweep`),
never from the steady-state solver the fit uses. Each mode is swept as on the bench:
from rest, the load rises through the table (0–0.4 N·m), then to 0.9 and 1.1 times the
published stall torque. Targets the model misses are marked ``xfail(strict=True)``
with the model's number in the reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.published import (
    BEST_FREQUENCY_HZ,
    DUAL,
    ROTOR,
    STALL_TORQUE,
    STATOR,
    TORQUES,
)
from usmdrive.plant.steady import load_curve
from usmdrive.sweep import Settings, Sweep, default_phase, differential_speeds

#: (mode, drive frequency Hz, published speeds rpm, speed tolerance, stall key)
CASES = {
    "stator": (Mode.STAT, 47500.0, STATOR, 0.05),
    "rotor": (Mode.ROT, 48000.0, ROTOR, 0.05),
    "dual": (Mode.DUAL, 47500.0, DUAL, 0.08),
}
#: targets the model misses, with its number (time-domain sweep of the shipped set):
#: none with the shipped set; a refit that misses one lists it here
MISSES: dict[object, str] = {}
#: how far below and above the published stall torque the load is set (stall within 10 %)
STALL_BRACKET = (0.9, 1.1)


@pytest.fixture(scope="module")
def plant():
    return params.load().plant


@pytest.fixture(scope="module")
def load_sweeps(plant):
    """Speed (rpm) at each table torque, then at 0.9 and 1.1 × the published stall."""
    result = {}
    for key, (mode, freq, _, _) in CASES.items():
        phase = default_phase(plant, mode, freq)
        stall = STALL_TORQUE[key]
        loads = [*TORQUES, STALL_BRACKET[0] * stall, STALL_BRACKET[1] * stall]
        points = Sweep(plant).run([Settings(mode, freq, 300.0, phase, t) for t in loads])
        result[key] = np.array([p.speed_rpm for p in points])
    return result


def _speed_case(key: str, index: int):
    reason = MISSES.get((key, index))
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(key, index, id=f"{key}-{TORQUES[index]:.1f}Nm", marks=marks)


def _stall_case(key: str):
    reason = MISSES.get(f"{key}-stall")
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(key, id=key, marks=marks)


@pytest.mark.parametrize(
    ("key", "index"), [_speed_case(k, i) for k in CASES for i in range(len(TORQUES))]
)
def test_speed_against_load_matches_the_paper(load_sweeps, key: str, index: int) -> None:
    _, _, table, tol = CASES[key]
    model = load_sweeps[key][index]
    paper = table[index]
    assert abs(model - paper) <= tol * paper, f"{model:.2f} rpm against {paper} rpm"


@pytest.mark.parametrize("key", [_stall_case(k) for k in CASES])
def test_stall_torque_within_ten_percent(load_sweeps, key: str) -> None:
    below, above = load_sweeps[key][len(TORQUES):]
    no_load = load_sweeps[key][0]
    # still turning just below the published stall, stopped just above it
    assert below > 0.02 * no_load, f"{below:.2f} rpm at 0.9 x {STALL_TORQUE[key]} N*m"
    assert abs(above) < 1e-3 * no_load, f"{above:.3f} rpm at 1.1 x {STALL_TORQUE[key]} N*m"


@pytest.mark.parametrize("key", list(CASES))
def test_time_domain_stall_is_the_steady_curves_largest_torque(plant, key: str) -> None:
    # The model's own stall, found by the steady solver, is where the time-domain motor
    # stops: still turning 3 % below it, stopped 3 % above it.
    mode, freq, _, _ = CASES[key]
    phase = default_phase(plant, mode, freq)
    stall = load_curve(Motor(plant), ideal_drive(mode, freq, 300.0, phase), 120).stall_torque
    loads = [0.0, 0.4, 0.97 * stall, 1.03 * stall]
    points = Sweep(plant).run([Settings(mode, freq, 300.0, phase, t) for t in loads])
    speeds = [p.speed_rpm for p in points]
    assert speeds[2] > 0.0, f"stopped at 0.97 x {stall:.3f} N*m"
    assert speeds[3] == 0.0, f"{speeds[3]:.3f} rpm at 1.03 x {stall:.3f} N*m"


def _peak_hz(plant, mode: Mode, centre_hz: float) -> float:
    """Frequency of the fastest no-load speed, swept downward from above resonance."""
    freqs = centre_hz + np.arange(400.0, -401.0, -100.0)
    points = Sweep(plant).run([Settings(mode, float(f), 300.0, 0.0, 0.0) for f in freqs])
    speeds = np.array([p.speed_rpm for p in points])
    k = int(np.argmax(speeds))
    assert 0 < k < len(freqs) - 1, "the peak lies at the edge of the swept band"
    # vertex of the parabola through the three fastest neighbours
    y0, y1, y2 = speeds[k - 1 : k + 2]
    step = freqs[k + 1] - freqs[k]
    return float(freqs[k] + 0.5 * step * (y0 - y2) / (y0 - 2.0 * y1 + y2))


@pytest.mark.parametrize(("mode", "key"), [(Mode.STAT, "stator"), (Mode.ROT, "rotor")])
def test_speed_against_frequency_peaks_at_the_best_frequency(plant, mode: Mode, key: str) -> None:
    target = BEST_FREQUENCY_HZ[key]
    peak = _peak_hz(plant, mode, target)
    assert abs(peak - target) <= 100.0, f"peak at {peak:.0f} Hz"


@pytest.fixture(scope="module")
def differential(plant):
    """DIFF at 47.5 kHz and 0.1 N*m: rotor speed (rpm) every 5 ms over 2 s of running,
    and the single modes at the same frequency and load."""
    torque = 0.1
    singles = {}
    for mode in (Mode.STAT, Mode.ROT):
        (pt,) = Sweep(plant).run([Settings(mode, 47500.0, 300.0, 0.0, torque)])
        singles[mode] = pt.speed_rpm
    return differential_speeds(plant, torque), singles


def test_differential_mode_runs_with_visible_ripple(differential) -> None:
    speeds, _ = differential
    mean = speeds.mean()
    assert mean > 0
    ripple = (speeds.max() - speeds.min()) / mean
    assert ripple > 0.05, f"peak-to-peak ripple {ripple:.1%} of the mean"


def test_differential_mode_runs_slower_than_the_stator_alone(differential) -> None:
    speeds, singles = differential
    assert speeds.mean() < singles[Mode.STAT]



def test_differential_mode_runs_slower_than_the_rotor_alone(differential) -> None:
    speeds, singles = differential
    assert speeds.mean() < singles[Mode.ROT], f"{speeds.mean():.1f} against {singles[Mode.ROT]:.1f}"
