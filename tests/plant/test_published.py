"""The published figures (Dong & Xu 2023), checked through the time-domain sweep.

Every number comes from integrating the plant in time (:class:`usmdrive.sweep.Sweep`,
the ideal drive of ``usmdrive report --drive ideal``), never from the steady-state
solver the fit uses. Each mode is swept as on the bench: from rest, the load rises
through the table (0–0.4 N·m), then to just below and above the published stall torque.
The same targets through the power chain (the report's default) are behind ``-m slow``.
Targets the model misses are marked ``xfail(strict=True)`` with the model's number in
the reason.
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
from usmdrive.sweep import DriveKind, Settings, Sweep, default_phase, run_settings

#: (mode, drive frequency Hz, published speeds rpm, speed tolerance at 0 and at
#: 0.1-0.4 N*m, stall band)
CASES = {
    "stator": (Mode.STAT, 47500.0, STATOR, (0.05, 0.05), 0.10),
    "rotor": (Mode.ROT, 48000.0, ROTOR, (0.05, 0.05), 0.10),
    "dual": (Mode.DUAL, 47500.0, DUAL, (0.03, 0.06), 0.05),
}
#: the differential drive's no-load speed: within this of the single modes' difference
DIFF_NO_LOAD_BAND = 0.15
#: targets the model misses, with its number (time-domain sweep of the shipped set): the
#: differential no-load speed, which one set cannot hold together with the dual curve's
#: loaded end (docs/plant.md, "Two targets that one parameter set cannot hold")
MISSES: dict[object, str] = {
    "differential-no-load": "15.44 rpm against the single modes' difference 12.19 (+27 %)",
}

#: the band the paper itself gives its load curves (8 %): a listed miss stays inside it
PUBLISHED_BAND = 0.08
#: targets missed through the power chain only (the slow test below), with its number:
#: the chain's drive puts the dual curve's loaded end 0.1-0.3 points above the ideal's
CHAIN_MISSES: dict[tuple[str, int], str] = {
    ("dual", 4): "34.11 rpm against 32.1 (+6.2 %, band 6 %)",
}


@pytest.fixture(scope="module")
def plant():
    return params.load().plant


@pytest.fixture(scope="module")
def load_sweeps():
    """Speed (rpm) at each table torque, then just below and above the published stall."""
    return _load_sweeps(params.load(), DriveKind.IDEAL)


def _load_sweeps(p: params.Params, drive: DriveKind) -> dict[str, np.ndarray]:
    result = {}
    for key, (mode, freq, _, _, band) in CASES.items():
        phase = default_phase(p.plant, mode, freq)
        stall = STALL_TORQUE[key]
        loads = [*TORQUES, (1 - band) * stall, (1 + band) * stall]
        settings = [Settings(mode, freq, 300.0, phase, t) for t in loads]
        result[key] = np.array([pt.speed_rpm for pt in run_settings(p, settings, drive)])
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
    _, _, table, tols, _ = CASES[key]
    tol = tols[0] if index == 0 else tols[1]
    model = load_sweeps[key][index]
    paper = table[index]
    assert abs(model - paper) <= tol * paper, f"{model:.2f} rpm against {paper} rpm"


@pytest.mark.parametrize("key", [_stall_case(k) for k in CASES])
def test_stall_torque_within_its_band(load_sweeps, key: str) -> None:
    below, above = load_sweeps[key][len(TORQUES):]
    no_load = load_sweeps[key][0]
    band = CASES[key][4]
    # still turning just below the published stall, stopped just above it
    assert below > 0.0, f"{below:.2f} rpm at {1 - band} x {STALL_TORQUE[key]} N*m"
    assert abs(above) < 1e-3 * no_load, \
        f"{above:.3f} rpm at {1 + band} x {STALL_TORQUE[key]} N*m"


@pytest.mark.parametrize("key", list(CASES))
def test_time_domain_stall_is_the_steady_curves_largest_torque(plant, key: str) -> None:
    # The model's own stall, found by the steady solver, is where the time-domain motor
    # stops: still turning 3 % below it, stopped 3 % above it.
    mode, freq, _, _, _ = CASES[key]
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
def differential() -> np.ndarray:
    """The differential drive's mean speed (rpm) at the table's loads, 47.5 kHz, as the
    report's table sweep runs it."""
    return _differential(params.load(), DriveKind.IDEAL)


def _differential(p: params.Params, drive: DriveKind) -> np.ndarray:
    phase = default_phase(p.plant, Mode.DIFF, 47500.0)
    settings = [Settings(Mode.DIFF, 47500.0, 300.0, phase, t) for t in TORQUES]
    return np.array([pt.speed_rpm for pt in run_settings(p, settings, drive)])


def _differential_checks(diff: np.ndarray, singles: dict[str, np.ndarray]) -> list[str]:
    """The differential targets that fail, as messages."""
    failed = []
    stator, rotor = (singles[k][: len(TORQUES)] for k in ("stator", "rotor"))
    gap = stator[0] - rotor[0]
    if abs(diff[0] - gap) > DIFF_NO_LOAD_BAND * gap:
        failed.append(f"no load {diff[0]:.2f} rpm against {gap:.2f} rpm")
    for t, d, s, r in zip(TORQUES, diff, stator, rotor, strict=True):
        if not d < min(s, r):
            failed.append(f"{d:.2f} rpm at {t} N*m, single modes {s:.2f} and {r:.2f}")
    if not diff[-1] > 0.0:
        failed.append(f"stopped at {TORQUES[-1]} N*m")
    return failed


def _diff_case(name: str):
    reason = MISSES.get(f"differential-{name}")
    marks = [pytest.mark.xfail(strict=True, reason=reason)] if reason else []
    return pytest.param(name, id=name, marks=marks)


@pytest.mark.parametrize("name", [_diff_case(n) for n in ("no-load", "slower", "turning")])
def test_the_differential_drive_matches_the_kinematics(differential, load_sweeps,
                                                       name: str) -> None:
    failed = _differential_checks(differential, load_sweeps)
    which = {"no-load": "no load", "slower": "single modes", "turning": "stopped"}[name]
    assert not [f for f in failed if which in f], failed


@pytest.mark.slow
def test_every_target_holds_through_the_power_chain() -> None:
    # the report's own sweeps: firmware, PWM, bridges and matching network make the drive
    p = params.load()
    sweeps = _load_sweeps(p, DriveKind.CHAIN)
    failed = _differential_checks(_differential(p, DriveKind.CHAIN), sweeps)
    for key, (_, _, table, tols, _) in CASES.items():
        speeds = sweeps[key]
        for i, paper in enumerate(table):
            tol = tols[0] if i == 0 else tols[1]
            missed = abs(speeds[i] - paper) > tol * paper
            if (key, i) in CHAIN_MISSES:
                if not missed:  # strict, as the xfails above: a miss that holds is news
                    failed.append(f"{key} {speeds[i]:.2f} rpm holds: drop it from CHAIN_MISSES")
                elif abs(speeds[i] - paper) > PUBLISHED_BAND * paper:
                    failed.append(f"{key} {speeds[i]:.2f} rpm outside the paper's own band")
            elif (key, i) not in MISSES and missed:
                failed.append(f"{key} {speeds[i]:.2f} rpm against {paper}")
        below, above = speeds[len(TORQUES):]
        if f"{key}-stall" not in MISSES and not (below > 0.0 and above == 0.0):
            failed.append(f"{key} stall: {below:.2f} / {above:.2f} rpm")
    failed = [f for f in failed if not any(
        m.startswith("differential-") and _DIFF_WORDS[m] in f for m in MISSES
        if isinstance(m, str))]
    assert not failed, failed


#: the message word of each differential target (for skipping the listed misses)
_DIFF_WORDS = {"differential-no-load": "no load", "differential-slower": "single modes",
               "differential-turning": "stopped"}
