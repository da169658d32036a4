"""What the firmware reports in the SCPI status registers, and its self-test (``*TST?``).

The operation condition says what the drive is doing (ramping, settling, ready for a
frequency tracker), the questionable condition what makes its readings or its drive
doubtful (a trip, bus sag, a hot vibrator, a sensor fault, a pulled-out rotor). Both
are pure functions of what the firmware knows at the end of a control period.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from usmdrive.protocol.status import OperationBit, QuestionableBit

#: vibrator temperature above which the questionable TEMPerature bit is set, degC
#: (assumed: well below the depolarisation range of the PZT, which starts near 150 degC)
OVERTEMP_C = 80.0
#: how long after reaching full amplitude the drive counts as settling, s (the
#: firmware's amplitude control starts trimming after 20 ms, PROTOCOL.md 6.4)
SETTLE_S = 0.02
# the bits as plain ints: or-ing an int with an IntFlag builds a flag each time, and
# the conditions are judged every control period
_CURRENT, _POWER = int(QuestionableBit.CURRENT), int(QuestionableBit.POWER)
_TEMPERATURE, _SENSOR = int(QuestionableBit.TEMPERATURE), int(QuestionableBit.SENSOR)
_PULLED_OUT = int(QuestionableBit.PULLED_OUT)
_RAMPING, _SETTLING = int(OperationBit.RAMPING), int(OperationBit.SETTLING)
_TRACKING_READY = int(OperationBit.TRACKING_READY)


class SelfTestBit(enum.IntFlag):
    """Bits of the ``*TST?`` result: 0 is a pass, each set bit a failed check."""

    STATOR_SENSOR = 1 << 0  #: the stator's INA226 does not acknowledge
    ROTOR_SENSOR = 1 << 1  #: the rotor's INA226 does not acknowledge
    BUS = 1 << 2  #: the hard switch is closed but the 12 V bus is below the threshold


@dataclass(frozen=True)
class DriveState:
    """What the conditions are judged on, at the end of one control period.

    Attributes
    ----------
    ramping : bool
        The amplitude is moving toward its target or a mode change is pending.
    full_for_s : float
        How long the output has been at full amplitude with the supply on, s (0: not).
    tripped : bool
        The overcurrent protection holds the bridges off.
    bus_low : bool
        Bus sag: the firmware's supervision holds the bridges off for undervoltage (106).
    hottest_c : float
        The warmer vibrator's temperature, degC.
    sensor_fault : bool
        A current sensor is not answering or its reading is judged frozen.
    pulled_out : bool
        At full amplitude the rotor has stood still long enough to be reported (104).
    turning : bool
        The rotor turns.
    """

    ramping: bool
    full_for_s: float
    tripped: bool
    bus_low: bool
    hottest_c: float
    sensor_fault: bool
    pulled_out: bool
    turning: bool


def questionable_condition(state: DriveState) -> int:
    """The questionable condition register's bits for ``state``."""
    bits = 0
    if state.tripped:
        bits |= _CURRENT
    if state.bus_low:
        bits |= _POWER
    if state.hottest_c > OVERTEMP_C:
        bits |= _TEMPERATURE
    if state.sensor_fault:
        bits |= _SENSOR
    if state.pulled_out:
        bits |= _PULLED_OUT
    return bits


def operation_condition(state: DriveState) -> int:
    """The operation condition register's bits for ``state``."""
    bits = 0
    if state.ramping:
        bits |= _RAMPING
    full = state.full_for_s > 0.0
    if full and state.full_for_s < SETTLE_S:
        bits |= _SETTLING
    if (
        full
        and state.full_for_s >= SETTLE_S
        and state.turning
        and not questionable_condition(state)
    ):
        bits |= _TRACKING_READY
    return bits


def self_test(
    sensors_answering: tuple[bool, bool], supply_on: bool, bus_v: float, undervoltage_v: float
) -> int:
    """``*TST?``: 0 when every check passes, else the :class:`SelfTestBit` of each failure.

    Parameters
    ----------
    sensors_answering : tuple of bool
        Whether the stator's and the rotor's sensor acknowledge a read now.
    supply_on : bool
        The hard switch is closed and the bus has been read behind it (the bus is
        only judged then).
    bus_v : float
        The bus voltage the firmware reads, V.
    undervoltage_v : float
        The undervoltage threshold, V.
    """
    result = 0
    if not sensors_answering[0]:
        result |= SelfTestBit.STATOR_SENSOR
    if not sensors_answering[1]:
        result |= SelfTestBit.ROTOR_SENSOR
    if supply_on and bus_v < undervoltage_v:
        result |= SelfTestBit.BUS
    return int(result)
