"""The bench's instruments read the plant as a laser velocimeter, a dynamometer and
thermocouples would; the dynamometer also applies the brake."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from usmdrive.firmware_model.readings import BenchReadings
from usmdrive.params.firmware import BenchParams
from usmdrive.plant.motor import Outputs


@dataclass
class Bench:
    """Dynamometer set point and the instruments' readings.

    Attributes
    ----------
    params : BenchParams
        Bench parameters.
    brake_nm : float
        Dynamometer braking torque set point, N·m.
    ambient_c : float
        Bench temperature now, °C (the parameter set's value unless a scenario moves it).
    """

    params: BenchParams
    brake_nm: float = 0.0
    ambient_c: float = field(init=False)

    def __post_init__(self) -> None:
        self.ambient_c = self.params.ambient_temp_c

    def read(self, plant: Outputs, temps_c: Sequence[float]) -> BenchReadings:
        """The instruments' readings: velocimeter, dynamometer, thermocouples (°C)."""
        return BenchReadings(
            speed_rpm=plant.speed_rpm,
            torque_nm=plant.shaft_torque_nm,
            power_w=plant.power_w,
            stator_temp_c=float(temps_c[0]),
            rotor_temp_c=float(temps_c[1]),
        )

