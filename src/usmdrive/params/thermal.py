"""Parameters of the motor's thermal behaviour: heat capacities, conduction, drift."""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.params.schema import param

DRIFT = "motor.md: resonance falls with temperature, order -10 Hz/K (-1 % to -2.5 % over 10-40 K)"
STEEL = "assumed: steel/bronze vibrator, c_p ~ 450 J/(kg K)"


@dataclass(frozen=True)
class ThermalParams:
    """Two thermal nodes, stator and rotor, conducting to the bench and to each other.

    Attributes
    ----------
    stator_capacity_j_per_k, rotor_capacity_j_per_k : float
        Heat capacity of each vibrator, J/K.
    stator_to_ambient_w_per_k, rotor_to_ambient_w_per_k : float
        Conductance to the bench (mounting, shaft, air), W/K.
    stator_to_rotor_w_per_k : float
        Conductance across the preloaded contact, W/K.
    resonance_drift_hz_per_k : float
        Change of each mode's resonance frequency with temperature, Hz/K.
    damping_drift_per_k : float
        Relative change of the modal damping with temperature, 1/K.
    dielectric_loss_tangent : float
        Loss tangent of the piezo ceramic: heat ``½ ω C0 tanδ |V|²`` per group.
    contact_heat_to_stator : float
        Share of the contact's slip loss that heats the stator (the rest the rotor), 1.
    """

    stator_capacity_j_per_k: float = param("J/K", STEEL + ", 0.3 kg stator ring",
                                           "stator heat capacity", low=0.0, low_open=True,
                                           high=1e5)
    rotor_capacity_j_per_k: float = param("J/K", STEEL + ", 0.27 kg rotor ring",
                                          "rotor heat capacity", low=0.0, low_open=True,
                                          high=1e5)
    stator_to_ambient_w_per_k: float = param(
        "W/K", "derived: tools/size_thermal.py, a 20 K rise in 10 min of a cold start at"
        " 0.2 N*m (stator alone, 47.5 kHz, 300 Vpp; a thermal time constant of minutes,"
        " motor.md)",
        "stator conductance to the bench", low=0.0, low_open=True, high=1e3)
    rotor_to_ambient_w_per_k: float = param(
        "W/K", "assumed: through the bearing and shaft, smaller than the stator's",
        "rotor conductance to the bench", low=0.0, low_open=True, high=1e3)
    stator_to_rotor_w_per_k: float = param("W/K", "assumed: across the preloaded contact",
                                           "stator-rotor conductance", low=0.0, high=1e3)
    resonance_drift_hz_per_k: float = param("Hz/K", DRIFT, "resonance drift with temperature",
                                            low=-500.0, high=500.0)
    damping_drift_per_k: float = param("1/K", "assumed: PZT and friction-layer losses grow "
                                       "with temperature", "relative damping drift",
                                       low=-0.1, high=0.1)
    dielectric_loss_tangent: float = param("1", "assumed: hard PZT (PZT-8 class) tan(delta)",
                                           "dielectric loss tangent", low=0.0, high=0.2)
    contact_heat_to_stator: float = param("1", "assumed: equal split at the interface",
                                          "share of slip loss heating the stator", low=0.0,
                                          high=1.0)
