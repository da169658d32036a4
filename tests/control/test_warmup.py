"""Closed loop through a real pty over ten simulated minutes of warm-up.

Cold start at 0.2 N*m: the losses heat the stator by about 20 K, its resonance falls
by about 200 Hz. A fixed-frequency drive loses speed; the trackers do not.
"""

from __future__ import annotations

import pytest

from usmdrive import params
from usmdrive.control import PhaseTracker, SpeedTracker

C0 = params.load().plant.stator.clamped_capacitance_f
WARMUP = {"load": [(0.0, 0.2)], "initial_temp_c": 25.0}
MINUTES_10 = 600.0


def _start(drive) -> None:
    drive.set_output(True)
    drive.step(0.3)


@pytest.mark.usm_scenario(**WARMUP)
def test_fixed_frequency_drive_loses_speed_as_the_motor_warms(usm_drive) -> None:
    _start(usm_drive)
    usm_drive.step(2.0)
    cold_speed = usm_drive.measure_speed()
    cold_temp = usm_drive.measure_temperature()
    for _ in range(10):
        usm_drive.step(60.0)
    hot_temp = usm_drive.measure_temperature()
    assert hot_temp - cold_temp > 15.0  # the rise the trackers below must ride out
    # 25.9 -> 23.6 rpm (-9 %) with the published set: the resonance falls by about
    # 190 Hz under a drive that stays put
    assert usm_drive.measure_speed() < 0.95 * cold_speed


@pytest.mark.usm_scenario(**WARMUP)
def test_speed_tracker_holds_its_set_point_for_ten_minutes(usm_drive) -> None:
    _start(usm_drive)
    target = 23.0
    result = SpeedTracker(usm_drive, c0_f=C0, target_rpm=target, period_s=0.1).run(MINUTES_10)
    print(result.summary())
    # Locked from the first sample inside the band; the error is the worst sample after
    # it, every counter step and amplitude trim of the ten minutes included.
    errors = [100.0 * (s["speed_rpm"] - target) / target for s in result.samples]
    first = next(i for i, e in enumerate(errors) if abs(e) < 2.0)
    assert result.lock_time_s == result.samples[first]["elapsed_s"]
    assert result.speed_error_pct_max == max(abs(e) for e in errors[first:])
    assert result.lock_time_s < 10.0
    assert result.speed_error_pct_max < 2.0
    assert not result.pulled_out
    assert usm_drive.measure_temperature() > 40.0


@pytest.mark.usm_scenario(**WARMUP)
def test_phase_tracker_stays_locked_for_ten_minutes(usm_drive) -> None:
    _start(usm_drive)
    result = PhaseTracker(usm_drive, c0_f=C0, period_s=0.1).run(MINUTES_10)
    print(result.summary())
    assert result.lock_time_s is not None and result.lock_time_s < 5.0
    assert result.phase_error_deg_max < 5.0  # the worst sample after the first in the band
    assert not result.pulled_out
    # it followed the resonance down as the stator warmed
    assert result.freq_final_hz < params.load().plant.stator.resonance_hz - 100.0
