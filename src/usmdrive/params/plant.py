"""Parameters of the motor plant: vibrators, contact and rotor mechanics.

Values live in ``usmdrive/data/published_motor.toml``; this module says what each
one is, its unit, its source and its admissible range. Fields whose source starts
with ``fit:`` are written by ``tools/calibrate.py``.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

from usmdrive.errors import ParameterError
from usmdrive.params.schema import param

GEOMETRY = "assumed: 60 mm class traveling-wave motor geometry (Zhao, Ultrasonic Motors, 2011)"
FIT = "fit: tools/calibrate.py against the load table of Dong & Xu 2023"
MODAL_MASS = (
    "stator assumed: 0.16 kg referred to the contact-surface amplitude (a 60 mm class steel "
    "vibrator ring with comb teeth weighs 0.2-0.3 kg; a travelling mode carries a large part "
    "of it; at resonance the load curves fix only the damping c = m w/Q, so the mass sets "
    "Q). rotor fit: tools/calibrate.py (a local fit, started at 0.072 kg): at its own "
    "resonance only c matters, but its detuning impedance m (w_r^2 - w^2) sets how much of "
    "its crest speed it keeps 0.5 kHz below it, where the dual and differential drives run"
)


class ContactModel(enum.Enum):
    """Which stator–rotor contact model the plant uses."""

    DISTRIBUTED = "distributed"  #: Dong & Xu: contact zone split at the stick point
    POINT = "point"  #: Mashimo & Terashima: contact at the wave crests only


@dataclass(frozen=True)
class VibratorParams:
    """One vibrator (stator or rotor): two identical bending modes in quadrature.

    Attributes
    ----------
    resonance_hz : float
        Free resonance frequency of each bending mode, Hz.
    modal_mass_kg : float
        Effective modal mass of one mode referred to the surface amplitude, kg.
    quality_factor : float
        Mechanical quality factor of one mode with the contact lifted, 1.
    force_factor_n_per_v : float
        Piezoelectric force factor: modal force per volt on the mode's piezo group, N/V.
    clamped_capacitance_f : float
        Clamped capacitance C0 of one piezo group, F.
    half_thickness_m : float
        Distance from the neutral plane to the contact surface, m.
    """

    resonance_hz: float = param("Hz", "Dong & Xu 2023 (best frequency)", "free resonance of a mode",
                                low=1e3, high=2e5)
    modal_mass_kg: float = param("kg", MODAL_MASS, "effective modal mass of one mode",
                                 low=0.0, low_open=True, high=10.0)
    quality_factor: float = param("1", FIT, "mechanical Q of one mode, contact lifted",
                                  low=1.0, high=1e5)
    force_factor_n_per_v: float = param("N/V", FIT, "modal force per volt on a piezo group",
                                        low=0.0, low_open=True, high=100.0)
    clamped_capacitance_f: float = param("F", "assumed: motor.md typical C0 (1–100 nF)",
                                         "clamped capacitance C0 of one piezo group",
                                         low=0.0, low_open=True, high=1e-5)
    half_thickness_m: float = param("m", GEOMETRY, "neutral plane to contact surface",
                                    low=0.0, low_open=True, high=0.05)

    @property
    def omega_r(self) -> float:
        """Resonance angular frequency, rad/s."""
        return 2.0 * math.pi * self.resonance_hz

    @property
    def stiffness_n_per_m(self) -> float:
        """Modal stiffness k = m ω_r², N/m."""
        return self.modal_mass_kg * self.omega_r**2

    @property
    def damping_n_s_per_m(self) -> float:
        """Modal damping c = m ω_r / Q, N·s/m."""
        return self.modal_mass_kg * self.omega_r / self.quality_factor

    @property
    def envelope_time_constant_s(self) -> float:
        """Envelope build-up time constant τ = 2m/c, s."""
        return 2.0 * self.modal_mass_kg / self.damping_n_s_per_m

    def bvd(self) -> tuple[float, float, float, float]:
        """Butterworth–Van Dyke equivalent (C0, R1, L1, C1) of one piezo group, SI units."""
        theta2 = self.force_factor_n_per_v**2
        return (
            self.clamped_capacitance_f,
            self.damping_n_s_per_m / theta2,
            self.modal_mass_kg / theta2,
            theta2 / self.stiffness_n_per_m,
        )


@dataclass(frozen=True)
class ContactParams:
    """The stator–rotor interface.

    Attributes
    ----------
    model : ContactModel
        Contact model: ``distributed`` (default) or ``point``.
    preload_n : float
        Axial preload pressing rotor on stator, N.
    radius_m : float
        Mean radius of the contact ring, m.
    width_m : float
        Radial width of the contact ring, m.
    wave_number : int
        Number of wavelengths around the ring (both vibrators), 1.
    friction_coefficient : float
        Coulomb friction coefficient of the friction layer, 1.
    normal_stiffness_n_per_m3 : float
        Normal stiffness of the friction layer per unit area, N/m³.
    tangential_stiffness_n_per_m3 : float
        Shear stiffness of the friction layer per unit area, N/m³; sets the sliding
        speed below which the layer shears instead of slipping.
    crest_offset_deg : float
        Angle between the rotor's and the stator's wave patterns as mounted, in
        electrical degrees (one wavelength = 360°).
    friction_rate_speed_m_per_s : float
        Sliding speed at which the friction coefficient has doubled (rate
        strengthening ``mu = mu0 (1 + |v_slip| / v_mu)``), m/s.
    layer_rate_speed_m_per_s : float
        Sliding speed at which the layer's shear stiffness has doubled (a viscoelastic
        layer stiffens with its shear rate: ``k_t (1 + |v_slip| / v_g)``), m/s.
    """

    model: ContactModel = param("", "design choice", "contact model")
    preload_n: float = param("N", "Dong & Xu 2023", "axial preload", low=0.0, low_open=True,
                             high=1e4)
    radius_m: float = param("m", GEOMETRY, "mean contact radius", low=0.0, low_open=True,
                            high=1.0)
    width_m: float = param("m", GEOMETRY, "radial width of the contact ring", low=0.0,
                           low_open=True, high=0.1)
    wave_number: int = param("1", GEOMETRY, "wavelengths around the ring", low=1, high=50)
    friction_coefficient: float = param("1", FIT, "Coulomb friction coefficient", low=0.0,
                                        low_open=True, high=2.0)
    normal_stiffness_n_per_m3: float = param("N/m^3", FIT, "normal layer stiffness per area",
                                             low=0.0, low_open=True, high=1e18)
    tangential_stiffness_n_per_m3: float = param("N/m^3", FIT, "shear layer stiffness per area",
                                                 low=0.0, low_open=True, high=1e18)
    crest_offset_deg: float = param(
        "deg", "assumed: as mounted (not fitted: the best phase of the dual drive absorbs it)",
        "mounting offset of the rotor's wave pattern", low=-180.0, high=180.0)
    friction_rate_speed_m_per_s: float = param(
        "m/s", FIT, "sliding speed that doubles the friction coefficient (rate strengthening)",
        low=0.0, low_open=True, high=100.0)
    layer_rate_speed_m_per_s: float = param(
        "m/s", FIT, "sliding speed that doubles the layer's shear stiffness (rate stiffening)",
        low=0.0, low_open=True, high=1e6)


@dataclass(frozen=True)
class MechanicsParams:
    """Rotor and shaft mechanics.

    Attributes
    ----------
    rotor_inertia_kg_m2 : float
        Rotor plus dynamometer shaft inertia about the axis, kg·m².
    bearing_viscous_n_m_s : float
        Viscous bearing loss coefficient, N·m·s/rad.
    bearing_friction_n_m : float
        Coulomb bearing friction torque while the rotor turns, N·m.
    breakaway_friction_n_m : float
        Static friction a stalled rotor must overcome to start (bearings, dynamometer
        coupling and the preloaded contact at rest), N·m; at least the running one.
    """

    rotor_inertia_kg_m2: float = param("kg*m^2",
                                       "assumed: 0.27 kg rotor vibrator ring at the 27 mm contact "
                                       "radius (M R^2 = 2e-4) plus the dynamometer coupling",
                                       "rotor and shaft inertia", low=0.0, low_open=True, high=1.0)
    bearing_viscous_n_m_s: float = param("N*m*s/rad", FIT, "viscous bearing loss", low=0.0,
                                         high=10.0)
    bearing_friction_n_m: float = param("N*m", "assumed: preloaded ball bearing",
                                        "Coulomb bearing friction", low=0.0, high=1.0)
    breakaway_friction_n_m: float = param(
        "N*m", "assumed: static friction of the preloaded bearings, coupling and contact at"
        " rest; sets the pull-out hysteresis of a loaded motor", "breakaway friction",
        low=0.0, high=2.0)


@dataclass(frozen=True)
class PlantParams:
    """The whole motor: stator, rotor, their contact and the rotor mechanics."""

    stator: VibratorParams
    rotor: VibratorParams
    contact: ContactParams
    mechanics: MechanicsParams

    def validate(self) -> None:
        """Cross-field checks that single ranges cannot express."""
        mech = self.mechanics
        if mech.breakaway_friction_n_m < mech.bearing_friction_n_m:
            raise ParameterError(
                "plant.mechanics.breakaway_friction_n_m: must be at least bearing_friction_n_m"
            )
        for name, vib in (("stator", self.stator), ("rotor", self.rotor)):
            if vib.half_thickness_m * self.contact.wave_number >= self.contact.radius_m:
                raise ParameterError(
                    f"plant.{name}.half_thickness_m: n*h0 must be below the contact radius"
                )
