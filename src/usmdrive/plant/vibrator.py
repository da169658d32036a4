"""A vibrator (stator or rotor): two bending modes in quadrature, in envelope form.

Each mode obeys ``m q'' + c q' + k q = Θ v − f_contact``. Writing ``q = Re(Q e^{jθ(t)})``
with ``θ' = ω`` the drive phase and dropping ``Q''`` (slowly varying envelope) gives

    (c + 2jωm) Q' = Θ V − (k − mω² + jωc) Q,

whose envelope at resonance builds up as ``1 − exp(−t c / 2m)`` — the Mashimo
time constant τ = 2m/c. The contact enters as extra damping ``c_contact`` that draws
exactly the power the contact takes (see :mod:`usmdrive.plant.motor`).

The two modes, A (driven by ``V sin ωt``) and B (by ``V cos ωt``), make the traveling
wave ``w(θ_s, t) = q_A sin nθ_s + q_B cos nθ_s``, whose forward and backward complex
amplitudes are ``(Q_B + jQ_A)/2`` and ``(Q_B − jQ_A)/2``.
"""

from __future__ import annotations

import cmath

from usmdrive.params.plant import VibratorParams


def exp_foh(z: complex) -> tuple[complex, complex, complex]:
    """``e^z``, ``φ1 = (e^z − 1)/z`` and ``φ2 = (e^z − 1 − z)/z²`` of the exponential integrator."""
    if abs(z) < 1e-4:
        ez = cmath.exp(z)
        return ez, 1.0 + z / 2.0 + z * z / 6.0, 0.5 + z / 6.0 + z * z / 24.0
    ez = cmath.exp(z)
    phi1 = (ez - 1.0) / z
    return ez, phi1, (phi1 - 1.0) / z


class Vibrator:
    """Modal constants of one vibrator, precomputed once.

    Parameters
    ----------
    params : VibratorParams
        The vibrator's parameters.
    wave_number : int
        Wavelengths around the ring.
    radius_m : float
        Contact radius, m (turns modal amplitude into crest surface speed).
    """

    def __init__(self, params: VibratorParams, wave_number: int, radius_m: float) -> None:
        self.params = params
        self.m = params.modal_mass_kg
        self.k = params.stiffness_n_per_m
        self.c = params.damping_n_s_per_m
        self.theta = params.force_factor_n_per_v
        self.c0 = params.clamped_capacitance_f
        #: crest tangential speed per unit amplitude and angular frequency: n h0 / R (1)
        self.lever = wave_number * params.half_thickness_m / radius_m

    def coefficients(self, omega: float, c_contact: float) -> tuple[complex, complex]:
        """``(λ, β)`` of ``Q' = λ Q + β F`` at drive ``omega`` (rad/s), extra damping (N·s/m)."""
        c = self.c + c_contact
        den = complex(c, 2.0 * omega * self.m)
        return -complex(self.k - self.m * omega * omega, omega * c) / den, 1.0 / den

    def admittance(self, omega: float, c_contact: float = 0.0) -> complex:
        """Steady-state modal response per newton ``Q/F = 1/(k − mω² + jωc)``, m/N."""
        c = self.c + c_contact
        return 1.0 / complex(self.k - self.m * omega * omega, omega * c)

    def motional_admittance(self, omega: float, c_contact: float = 0.0) -> complex:
        """Steady motional current per volt on the group, ``jω Θ² Q/F``, S (the mode
        settled at drive ``omega``, rad/s, with the contact's extra damping, N·s/m)."""
        return 1j * omega * self.theta ** 2 * self.admittance(omega, c_contact)

    def group_current(self, omega: float, voltage: complex, amplitude: complex) -> complex:
        """Terminal current phasor of a piezo group: ``jωC0 V + Θ jω Q``, A."""
        return 1j * omega * (self.c0 * voltage + self.theta * amplitude)

    def motional_current(self, omega: float, amplitude: complex) -> complex:
        """Motional branch current phasor ``Θ jω Q`` (modal velocity times Θ), A."""
        return 1j * omega * self.theta * amplitude
