"""The measurement queries' answers from the readings of one moment.

Kept apart from :class:`~usmdrive.firmware_model.Firmware` so that the live firmware
and a snapshot of it (taken at the end of a tick, read by another thread) answer
``MEAS:...?`` with one and the same code.
"""

from __future__ import annotations

from usmdrive.firmware_model.phase_detector import phase_deg
from usmdrive.firmware_model.readings import BenchReadings, ChainReadings
from usmdrive.protocol import CommandId, Vibrator

#: the measurement queries :func:`reading` answers (not the ripple: it needs history)
READINGS = frozenset(
    {
        CommandId.MEAS_SPE,
        CommandId.MEAS_TORQ,
        CommandId.MEAS_POW,
        CommandId.MEAS_FREQ,
        CommandId.MEAS_CURR,
        CommandId.MEAS_PHAS,
        CommandId.MEAS_VOLT,
        CommandId.MEAS_CURR_AC,
        CommandId.MEAS_TEMP,
    }
)


def reading(
    cid: CommandId,
    which: object,
    bench: BenchReadings,
    chain: ChainReadings,
    currents: tuple[float, float] | list[float],
    produced_hz: float,
) -> float:
    """The value of the measurement query ``cid`` (one of :data:`READINGS`).

    Parameters
    ----------
    cid : CommandId
        The query.
    which : Vibrator or None
        Its optional ``STAT|ROT`` argument.
    bench : BenchReadings
        The bench instruments' last readings.
    chain : ChainReadings
        The driver board's last readings.
    currents : sequence of float
        The stator's and the rotor's bridge current from the I2C sensors, A.
    produced_hz : float
        The frequency the PWM counter produces for the frequency setting, Hz.
    """
    if cid is CommandId.MEAS_SPE:
        return bench.speed_rpm
    if cid is CommandId.MEAS_TORQ:
        return bench.torque_nm
    if cid is CommandId.MEAS_POW:
        return bench.power_w
    if cid is CommandId.MEAS_FREQ:
        return produced_hz
    if cid is CommandId.MEAS_CURR:
        if which is Vibrator.STAT:
            return currents[0]
        if which is Vibrator.ROT:
            return currents[1]
        return currents[0] + currents[1]
    k = 2 if which is Vibrator.ROT else 0
    if cid is CommandId.MEAS_PHAS:
        return phase_deg(chain.piezo_voltages[k], chain.group_currents[k])
    if cid is CommandId.MEAS_VOLT:
        return 2.0 * abs(chain.piezo_voltages[k])
    if cid is CommandId.MEAS_CURR_AC:
        return abs(chain.group_currents[k])
    if cid is CommandId.MEAS_TEMP:
        return bench.rotor_temp_c if which is Vibrator.ROT else bench.stator_temp_c
    raise ValueError(f"{cid.value}? is not a reading")
