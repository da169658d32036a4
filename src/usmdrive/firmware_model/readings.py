"""What the firmware sees of the hardware each control period."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ChainReadings:
    """Analog quantities at the driver board, handed in by the engine.

    Attributes
    ----------
    piezo_voltages : tuple of complex
        Voltage phasors of the groups A, B, A′, B′, V peak.
    group_currents : tuple of complex
        Current phasors into the groups A, B, A′, B′, A peak.
    supply_currents : tuple of float
        True mean 12 V supply current of the stator's and the rotor's bridges, A.
    bus_voltage_v : float
        12 V bus voltage behind the hard switch, from the board's supervisor, V.
    """

    piezo_voltages: tuple[complex, complex, complex, complex]
    group_currents: tuple[complex, complex, complex, complex]
    supply_currents: tuple[float, float]
    bus_voltage_v: float = 0.0


IDLE = ChainReadings((0j, 0j, 0j, 0j), (0j, 0j, 0j, 0j), (0.0, 0.0))


@dataclass(frozen=True)
class BenchReadings:
    """The bench instruments around the motor (velocimeter, dynamometer, thermocouples).

    Attributes
    ----------
    speed_rpm : float
        Rotor speed, rpm, signed.
    torque_nm : float
        Shaft torque at the dynamometer, N·m.
    power_w : float
        Mechanical output power, W.
    stator_temp_c, rotor_temp_c : float
        Vibrator temperatures, °C.
    """

    speed_rpm: float = 0.0
    torque_nm: float = 0.0
    power_w: float = 0.0
    stator_temp_c: float = 25.0
    rotor_temp_c: float = 25.0
