"""The tick-length policy on its own: single periods, ramp ticks, quiet macro-ticks."""

from __future__ import annotations

import dataclasses

import pytest

from usmdrive.firmware_model import RESET, DriveSettings, RegisterChange
from usmdrive.sim.scenario import Profile, Scenario
from usmdrive.sim.ticks import (
    MACRO_PERIODS,
    QUIET_CHANGE,
    RAMP_PERIODS,
    TickLengths,
    periods_to_breakpoint,
)

DT = 1e-3
CLOCK_HZ = 100e6


@dataclasses.dataclass
class FakeFirmware:
    settings: DriveSettings = RESET
    ramping: bool = False
    still: bool = True

    def only_ramping(self) -> bool:
        return self.ramping

    def quiescent(self) -> bool:
        return self.still


def _steady(rate: float = 0.0) -> tuple[TickLengths, FakeFirmware]:
    """A policy after one tick that held the registers with the speed moving by
    ``rate`` (relative, per period)."""
    ticks, fw = TickLengths(DT, CLOCK_HZ), FakeFirmware()
    ticks.ran(fw, 1, RegisterChange.HELD, 10.0, 10.0 + rate * 11.0)
    return ticks, fw


def test_first_tick_after_reset_is_a_single_period() -> None:
    ticks = TickLengths(DT, CLOCK_HZ)
    assert ticks.periods(FakeFirmware(), 0.0, None, MACRO_PERIODS) == 1


def test_a_quiet_stretch_grows_to_the_macro_tick_and_stops_at_a_breakpoint() -> None:
    ticks, fw = _steady()
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == MACRO_PERIODS
    assert ticks.periods(fw, 0.0, None, 7) == 7


@pytest.mark.parametrize("rate, periods", [(1e-6, 100), (2e-5, 5), (1e-3, 1)])
def test_a_quiet_tick_spans_at_most_quiet_change_of_speed(rate: float, periods: int) -> None:
    ticks, fw = _steady(rate)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == periods
    assert periods == max(1, int(QUIET_CHANGE / rate + 1e-9))


def test_a_ramp_runs_in_ramp_ticks() -> None:
    ticks, fw = TickLengths(DT, CLOCK_HZ), FakeFirmware(ramping=True, still=False)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 1  # the ramp has not started
    ticks.ran(fw, 1, RegisterChange.NEW, 0.0, 0.0)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == RAMP_PERIODS
    assert ticks.periods(fw, 0.0, None, 3) == 3


def test_new_registers_or_a_running_timer_make_single_periods() -> None:
    ticks, fw = _steady()
    ticks.ran(fw, 1, RegisterChange.NEW, 10.0, 10.0)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 1
    ticks, fw = _steady()
    fw.still = False  # a debounce or a suspect sensor under way
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 1


def test_a_trim_keeps_the_tick_length_the_drift_allowed() -> None:
    ticks, fw = _steady(1e-6)
    ticks.ran(fw, 100, RegisterChange.TRIMMED, 10.0, 20.0)  # a jump: not the drift
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 100


def test_a_command_that_changes_the_registers_makes_a_single_period() -> None:
    ticks, fw = _steady()
    fw.settings = dataclasses.replace(RESET, frequency_hz=47400.0)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 1
    # a setting that does not decide the registers (the brake) leaves the tick long
    ticks, fw = _steady()
    fw.settings = dataclasses.replace(RESET, load_torque_nm=0.1)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == MACRO_PERIODS
    # a frequency within the same period count is the same registers
    ticks, fw = _steady()
    fw.settings = dataclasses.replace(RESET, frequency_hz=47500.1)
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == MACRO_PERIODS


def test_the_modulators_settling_look_is_not_stepped_over() -> None:
    ticks, fw = _steady()
    assert ticks.periods(fw, 0.010, 0.0155, MACRO_PERIODS) == 6  # 5.5 periods away
    assert ticks.periods(fw, 0.010, 0.005, MACRO_PERIODS) == 1  # overdue


def test_a_hardware_change_makes_a_single_period() -> None:
    ticks, fw = _steady()
    ticks.hardware_changed()
    assert ticks.periods(fw, 0.0, None, MACRO_PERIODS) == 1


def test_periods_to_breakpoint() -> None:
    assert periods_to_breakpoint(Scenario(), 0.0, DT) == MACRO_PERIODS
    scenario = Scenario(load=Profile((0.0, 0.05, 1.0), (0.0, 0.1, 0.1)))
    assert periods_to_breakpoint(scenario, 0.0, DT) == 50
    assert periods_to_breakpoint(scenario, 0.05, DT) == 950
    assert periods_to_breakpoint(scenario, 0.9995, DT) == 1
    assert periods_to_breakpoint(scenario, 2.0, DT) == MACRO_PERIODS
