#!/usr/bin/env python3
"""Estimate what the model leaves out: the undriven vibrator's response to the contact.

In a single mode the model holds the undriven vibrator still: the contact loads only
the driven one (docs/plant.md, "The undriven vibrator"). On the motor it is a ring
near its own resonance, pressed by the same traveling pattern of pressure and stress.
For the stator alone (47.5 kHz, rotor undriven) and the rotor alone (48.0 kHz, stator
undriven), ideal drive at 300 Vpp, at the table's loads, this prints, from the steady
solver's operating point:

* ``F1``: the traveling first harmonic of the contact pressure, as a force on a mode
  shaped like the wave, ``R0 w k_n xi (a - sin a cos a)``, N, and ``k_zone = F1 / xi``,
  its secant stiffness against the driven wave's amplitude ``xi``, N/m;
* ``|Z|``: the undriven vibrator's dynamic stiffness ``|k - m w^2 + j w c|`` at the
  drive frequency, N/m, and ``F1 / |Z|``, the amplitude that force would give the
  undriven ring, beside the driven wave's own ``xi``, um;
* ``drag``: the crest speed the friction's first harmonic would take away by dragging
  the undriven ring's surface along, to first order and before any refit,
  ``Re((L_u/L_d)^2 c_contact Y_u) V``, rpm (``Y_u = j w / Z``, ``c_contact`` the
  driven vibrator's contact damping, ``V`` the crest speed).

These are order-of-magnitude estimates on the shipped set, not a model.

Usage::

    python tools/passive_vibrator.py [--params FILE]
"""

from __future__ import annotations

import argparse
import math

from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.motor import RPM_PER_RAD_S
from usmdrive.plant.published import TORQUES
from usmdrive.plant.steady import at_speed, load_curve

#: (mode, drive frequency in Hz) of each single mode
CURVES = ((Mode.STAT, 47500.0), (Mode.ROT, 48000.0))
#: drive amplitude, Vpp
VOLTAGE_VPP = 300.0


def main(argv: list[str] | None = None) -> int:
    """Print the estimates for both single modes; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="parameter file (default: shipped)")
    args = parser.parse_args(argv)
    p = params.load(args.params)
    motor = Motor(p.plant)
    contact = p.plant.contact
    for mode, freq in CURVES:
        driven, undriven = (
            (motor.stator, motor.rotor) if mode is Mode.STAT else (motor.rotor, motor.stator)
        )
        drive = ideal_drive(mode, freq, VOLTAGE_VPP)
        w = drive.omega
        z = undriven.k - undriven.m * w**2 + 1j * w * undriven.c
        lever_ratio = (undriven.lever / driven.lever) ** 2
        curve = load_curve(motor, drive, 80)
        print(f"{mode.name} {freq / 1000:.1f} kHz, undriven |Z| {abs(z):.3g} N/m")
        for torque in TORQUES:
            speed = curve.speed_at(torque)
            point = at_speed(motor, drive, speed)
            # the contact as the steady solver evaluated it at this point
            waves, state, c_stator, c_rotor = motor._contact(point.modes, 0.0, speed, w)
            c_contact = c_stator if mode is Mode.STAT else c_rotor
            a = state.half_angle_rad
            k_zone = (
                contact.radius_m * contact.width_m * contact.normal_stiffness_n_per_m3
                * (a - math.sin(a) * math.cos(a))
            )
            f1 = k_zone * waves.amplitude
            drag = (lever_ratio * c_contact * 1j * w / z).real * waves.speed / motor.radius
            print(
                f"  {torque:.1f} N*m: speed {speed * RPM_PER_RAD_S:6.2f} rpm, zone "
                f"{math.degrees(a):5.1f} deg, F1 {f1:5.1f} N, k_zone {k_zone:.3g} N/m "
                f"({k_zone / abs(z):.2f} |Z|), xi {waves.amplitude * 1e6:.3f} um, "
                f"F1/|Z| {f1 / abs(z) * 1e6:.3f} um, c_contact {c_contact:6.1f} N*s/m, "
                f"drag {drag * RPM_PER_RAD_S:5.2f} rpm"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
