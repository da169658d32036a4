#!/usr/bin/env python3
"""Split each load curve's speed into the net wave's crest speed and the slip below it.

For the stator alone (47.5 kHz), the rotor alone (48.0 kHz and 47.5 kHz) and the dual
drive (47.5 kHz, its best phase), ideal drive at 300 Vpp, at the table's loads: the
steady rotor speed, the crest speed of the summed wave at that point (its modal
envelopes from :func:`usmdrive.plant.steady.at_speed`), both in rpm, their
difference (the contact's slip) and the four modal amplitudes, µm. The vibrations'
sag is how far the crest speed falls with load; the rest of the droop is slip
(docs/plant.md, "Where the droop comes from").

Usage::

    python tools/droop_split.py [--params FILE]
"""

from __future__ import annotations

import argparse

from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.motor import RPM_PER_RAD_S
from usmdrive.plant.published import TORQUES
from usmdrive.plant.steady import at_speed, load_curve
from usmdrive.sweep import default_phase

#: (mode, drive frequency in Hz) of each curve
CURVES = ((Mode.STAT, 47500.0), (Mode.ROT, 48000.0), (Mode.ROT, 47500.0), (Mode.DUAL, 47500.0))
#: drive amplitude, Vpp
VOLTAGE_VPP = 300.0


def main(argv: list[str] | None = None) -> int:
    """Print the split of every curve of :data:`CURVES`; returns the exit status."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--params", default=None, help="parameter file (default: shipped)")
    args = parser.parse_args(argv)
    p = params.load(args.params)
    motor = Motor(p.plant)
    for mode, freq in CURVES:
        phase = default_phase(p.plant, mode, freq) if mode is Mode.DUAL else 0.0
        drive = ideal_drive(mode, freq, VOLTAGE_VPP, phase)
        curve = load_curve(motor, drive, 80)
        print(f"{mode.name} {freq / 1000:.1f} kHz")
        for torque in TORQUES:
            speed = curve.speed_at(torque)
            point = at_speed(motor, drive, speed)
            crest = abs(motor.waves(point.modes, 0.0, drive.omega).speed) / motor.radius
            amplitudes = " ".join(f"{abs(q) * 1e6:.3f}" for q in point.modes)
            print(
                f"  {torque:.1f} N*m: speed {speed * RPM_PER_RAD_S:6.2f} rpm, crest "
                f"{crest * RPM_PER_RAD_S:6.2f} rpm, slip {(crest - speed) * RPM_PER_RAD_S:6.2f}"
                f" rpm, |Q| {amplitudes} um"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
