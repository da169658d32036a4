"""The compiled plant kernel against its reference, the Python :class:`Motor`."""

import dataclasses

import numpy as np
import pytest

from usmdrive import jit, params
from usmdrive.modes import Direction, Mode
from usmdrive.params.plant import ContactModel
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.vibrator import Vibrator

RTOL = 1e-9


@pytest.fixture(scope="module")
def plant():
    return params.load().plant


def _outputs_row(out) -> list[float]:
    return [
        out.speed_rad_s, out.shaft_torque_nm, out.power_w,
        *dataclasses.astuple(out.contact), *dataclasses.astuple(out.waves),
        *out.contact_damping,
        *(z.real for z in out.group_currents), *(z.imag for z in out.group_currents),
        *(z.real for z in out.motional_currents), *(z.imag for z in out.motional_currents),
    ]


def _trajectory(plant, mode: Mode, compiled: bool, monkeypatch) -> tuple[np.ndarray, ...]:
    """States, outputs and derivatives along a soft start, load steps up to stall and
    back, a reversal, single steps and rotor-only steps, on one path."""
    monkeypatch.setattr(jit, "ENABLED", compiled)
    motor = Motor(plant)
    phase = 60.0 if mode in (Mode.DUAL, Mode.DIFF) else 0.0
    drive = ideal_drive(mode, 47500.0, 300.0, phase)
    rest = drive._replace(va=0j, vb=0j, vap=0j, vbp=0j)
    states, rows, slopes = [], [], []

    def record(d) -> None:
        states.append(motor.x.copy())
        rows.append(_outputs_row(motor.outputs(d)))
        slopes.append(motor.rhs(0.0, motor.x, d))

    motor.advance(0.05, rest, drive)
    record(drive)
    # 2 N·m stalls the rotor: the set-valued friction holds it, then lets it go
    for torque in (0.0, 0.2, 2.0, 0.0):
        loaded = drive._replace(load_torque=torque)
        for _ in range(3):
            motor.advance(0.01, loaded)
            record(loaded)
    back = ideal_drive(mode, 46500.0, 250.0, phase, Direction.REV, 0.05)
    motor.advance(0.02, drive, back)  # frequency, voltages and load ramped together
    record(back)
    for _ in range(3):
        motor.step(2e-5, back)
        record(back)
        motor.step_rotor(2e-5, back)
        record(back)
    # heating swaps the vibrators for retuned ones: the kernel must follow
    warm = dataclasses.replace(plant.stator, quality_factor=0.9 * plant.stator.quality_factor,
                               resonance_hz=plant.stator.resonance_hz - 50.0)
    motor.stator = Vibrator(warm, plant.contact.wave_number, plant.contact.radius_m)
    motor.advance(0.01, back)
    record(back)
    assert (motor._packed is not None) is compiled  # the path asked for was taken
    return np.array(states), np.array(rows), np.array(slopes)


@pytest.mark.parametrize("model", list(ContactModel))
@pytest.mark.parametrize("mode", list(Mode))
def test_kernel_trajectory_equals_reference(plant, model, mode, monkeypatch) -> None:
    plant = dataclasses.replace(plant, contact=dataclasses.replace(plant.contact, model=model))
    reference = _trajectory(plant, mode, False, monkeypatch)
    compiled = _trajectory(plant, mode, True, monkeypatch)
    assert reference[0][:, 8].max() > 1.0  # the rotor ran
    assert (reference[0][:, 8] == 0.0).any()  # and the brake held it
    for ref, got in zip(reference, compiled, strict=True):
        # relative to each quantity's scale over the run (some pass through zero)
        scale = np.maximum(np.abs(ref), np.abs(ref).max(axis=0))
        err = np.abs(got - ref)
        assert np.all(err <= RTOL * scale), float(np.max(err / np.where(scale > 0, scale, 1.0)))
