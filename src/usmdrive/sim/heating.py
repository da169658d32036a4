"""The motor's losses heating its vibrators, and their tuning following the temperature.

The losses are summed tick by tick and the thermal network (time constants of minutes)
is stepped with their mean every THERMAL_STEP_S: the energy is the same, at a fraction
of the cost of a step per control period. The vibrators' resonance and damping are
re-derived once the temperatures have moved by TEMP_STEP_K.
"""

from __future__ import annotations

import numpy as np

from usmdrive.params import Params
from usmdrive.params.plant import VibratorParams
from usmdrive.plant import Drive, Motor, Outputs
from usmdrive.plant.thermal import ThermalNetwork, drifted, heat_sources
from usmdrive.plant.vibrator import Vibrator

#: temperature the parameter set's resonances and damping are stated at, degC
REFERENCE_TEMP_C = 25.0
#: temperature change that re-derives the vibrators' resonance and damping, K
TEMP_STEP_K = 0.02
#: simulated time over which the losses are summed before the thermal network steps, s
THERMAL_STEP_S = 0.05


class Heating:
    """Losses into the thermal network, and the vibrators at its temperatures.

    Parameters
    ----------
    params : Params
        The parameter set (its thermal and contact parameters).
    thermal : ThermalNetwork
        The vibrators' thermal state.
    """

    def __init__(self, params: Params, thermal: ThermalNetwork) -> None:
        self.params = params
        self.thermal = thermal
        self._applied = thermal.temps.copy()
        #: losses summed since the thermal network last stepped, J, over that time, s
        self._heat_j, self._heat_s = (0.0, 0.0), 0.0

    def add(
        self, dt: float, motor: Motor, drive: Drive, outputs: Outputs, ambient_c: float
    ) -> bool:
        """Add a tick's losses (``dt`` s at ``drive``); True when the vibrators need
        retuning (:meth:`vibrators`)."""
        stator_w, rotor_w = heat_sources(motor, drive, outputs, self.params.thermal)
        self._heat_j = (self._heat_j[0] + stator_w * dt, self._heat_j[1] + rotor_w * dt)
        self._heat_s += dt
        if self._heat_s < THERMAL_STEP_S - 1e-12:
            return False
        h = self._heat_s
        self.thermal.step(h, (self._heat_j[0] / h, self._heat_j[1] / h), ambient_c)
        self._heat_j, self._heat_s = (0.0, 0.0), 0.0
        return bool(np.max(np.abs(self.thermal.temps - self._applied)) >= TEMP_STEP_K)

    def vibrators(self, stator: VibratorParams, rotor: VibratorParams) -> tuple[Vibrator, Vibrator]:
        """The stator and rotor with ``stator`` and ``rotor`` (stated at REFERENCE_TEMP_C)
        drifted to the present temperatures."""
        temps = self.thermal.temps
        self._applied = temps.copy()
        ref = REFERENCE_TEMP_C
        cp = self.params.plant.contact
        thermal = self.params.thermal
        return (
            Vibrator(drifted(stator, temps[0] - ref, thermal), cp.wave_number, cp.radius_m),
            Vibrator(drifted(rotor, temps[1] - ref, thermal), cp.wave_number, cp.radius_m),
        )
