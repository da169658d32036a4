"""Time-domain behaviour of the assembled plant."""

import dataclasses
import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive import params
from usmdrive.modes import Direction, Mode
from usmdrive.plant import Motor, ideal_drive
from usmdrive.plant.steady import at_speed, load_curve
from usmdrive.sweep import Settings, Sweep, default_phase, settle


@pytest.fixture(scope="module")
def plant():
    return params.load().plant


def _running(plant, mode, freq=47500.0, torque=0.0, phase=0.0, direction=Direction.FWD):
    motor = Motor(plant)
    drive = ideal_drive(mode, freq, 300.0, phase, direction, torque)
    motor.advance(0.1, drive._replace(va=0j, vb=0j, vap=0j, vbp=0j), drive)
    settle(motor, drive)
    return motor, drive


def test_envelope_builds_up_with_time_constant_2m_over_c(plant) -> None:
    # Lift the rotor (negligible preload) so the stator rings freely at resonance.
    light = dataclasses.replace(plant, contact=dataclasses.replace(plant.contact, preload_n=1e-6))
    motor = Motor(light)
    drive = ideal_drive(Mode.STAT, plant.stator.resonance_hz, 300.0)
    tau = 2 * plant.stator.modal_mass_kg / plant.stator.damping_n_s_per_m
    assert_allclose(tau, plant.stator.envelope_time_constant_s)
    times = np.linspace(tau / 4, 4 * tau, 16)
    amps = []
    t_prev = 0.0
    for t in times:
        motor.advance(t - t_prev, drive)
        t_prev = t
        amps.append(abs(complex(motor.x[0], motor.x[1])))
    final = abs(plant.stator.force_factor_n_per_v * 150.0 / (plant.stator.damping_n_s_per_m
                                                             * drive.omega))
    assert_allclose(np.array(amps) / final, 1 - np.exp(-times / tau), atol=2e-3)


def test_energy_balance_in_steady_running(plant) -> None:
    for mode, torque in ((Mode.STAT, 0.2), (Mode.ROT, 0.1), (Mode.DUAL, 0.3)):
        freq = 48000.0 if mode is Mode.ROT else 47500.0
        phase = default_phase(plant, mode, freq)
        motor, drive = _running(plant, mode, freq, torque, phase)
        out = motor.outputs(drive)
        w = out.speed_rad_s
        volts = (drive.va, drive.vb, drive.vap, drive.vbp)
        p_elec = sum(
            0.5 * (v * i.conjugate()).real
            for v, i in zip(volts, out.group_currents, strict=True)
        )
        q = motor.modes(motor.x)
        vibs = (motor.stator, motor.stator, motor.rotor, motor.rotor)
        p_modes = sum(
            0.5 * v.c * drive.omega**2 * abs(qi) ** 2 for v, qi in zip(vibs, q, strict=True)
        )
        p_slip = out.contact.power_w - out.contact.force_n * w * motor.radius
        p_bearing = motor.viscous * w * w + motor.bearing_friction * abs(w)
        p_out = out.shaft_torque_nm * w
        assert p_out > 0
        assert_allclose(p_elec, p_out + p_modes + p_slip + p_bearing, rtol=1e-2)


def test_brake_holds_at_standstill_and_never_drives(plant) -> None:
    motor = Motor(plant)
    held = ideal_drive(Mode.STAT, 47500.0, 0.0, load_torque=1.5)
    motor.advance(0.5, held)
    assert motor.x[8] == 0.0
    assert motor.outputs(held).shaft_torque_nm == 0.0
    # Running, then a brake far above stall: the rotor stops, and does not reverse.
    motor, drive = _running(plant, Mode.STAT)
    heavy = drive._replace(load_torque=2.0)
    for _ in range(50):
        motor.advance(0.01, heavy)
        assert motor.x[8] >= 0.0
    assert motor.x[8] == 0.0


def test_reverse_direction_turns_the_rotor_backwards(plant) -> None:
    fwd, _ = _running(plant, Mode.STAT, torque=0.1)
    rev, _ = _running(plant, Mode.STAT, torque=0.1, direction=Direction.REV)
    assert fwd.x[8] > 0
    assert_allclose(rev.x[8], -fwd.x[8], rtol=1e-6)


def test_time_domain_settles_on_the_steady_solution(plant) -> None:
    for torque in (0.0, 0.2, 0.4):
        motor, drive = _running(plant, Mode.STAT, torque=torque)
        curve = load_curve(Motor(plant), drive, 200)
        assert_allclose(motor.x[8], curve.speed_at(torque), rtol=2e-3)
        point = at_speed(Motor(plant), drive, float(motor.x[8]))
        assert_allclose(point.torque_nm, torque, atol=2e-3)


def test_same_direction_drive_at_its_best_phase_barely_ripples(plant) -> None:
    # (the differential drive's ripple is a published target: test_published.py)
    torque = 0.1
    motor, drive = _running(plant, Mode.DUAL, torque=torque,
                            phase=default_phase(plant, Mode.DUAL, 47500.0))
    dual = []
    for _ in range(100):
        motor.advance(0.005, drive)
        dual.append(motor.x[8])
    assert (max(dual) - min(dual)) / np.mean(dual) < 1e-3


def test_best_phase_is_a_property_of_the_motor(plant) -> None:
    phi = default_phase(plant, Mode.DUAL, 47500.0)
    assert abs(phi) > 5.0
    speeds = {}
    for offset in (-60.0, -20.0, 0.0, 20.0, 60.0):
        (pt,) = Sweep(plant).run([Settings(Mode.DUAL, 47500.0, 300.0, phi + offset, 0.0)])
        speeds[offset] = pt.speed_rpm
    assert speeds[0.0] == max(speeds.values())
    assert math.isclose(speeds[20.0], speeds[-20.0], rel_tol=0.05)


def _power_terms(motor: Motor, drive) -> tuple[float, float]:
    """Electrical power in, and its sinks (brake, modes, slip, bearing), W."""
    out = motor.outputs(drive)
    w = out.speed_rad_s
    volts = (drive.va, drive.vb, drive.vap, drive.vbp)
    p_elec = sum(0.5 * (v * i.conjugate()).real
                 for v, i in zip(volts, out.group_currents, strict=True))
    q = motor.modes(motor.x)
    vibs = (motor.stator, motor.stator, motor.rotor, motor.rotor)
    p_modes = sum(0.5 * v.c * drive.omega**2 * abs(qi) ** 2 for v, qi in zip(vibs, q, strict=True))
    p_slip = out.contact.power_w - out.contact.force_n * w * motor.radius
    p_bearing = motor.viscous * w * w + motor.bearing_friction * abs(w)
    return p_elec, out.shaft_torque_nm * w + p_modes + p_slip + p_bearing


def test_energy_balance_of_the_differential_drive_over_its_ripple(plant) -> None:
    # Counter-running waves: the stator pays more than the contact power and the rotor's
    # wave is pumped by the difference; on average nothing is created or lost.
    phase = default_phase(plant, Mode.DIFF, 47500.0)
    motor, drive = _running(plant, Mode.DIFF, 47500.0, 0.1, phase)
    terms = []
    for _ in range(300):
        motor.advance(0.005, drive)
        terms.append(_power_terms(motor, drive))
    p_in, p_sinks = np.mean(terms, axis=0)
    assert p_in > 0
    assert_allclose(p_in, p_sinks, rtol=1e-2)


def test_stator_pays_more_than_the_contact_power_in_the_differential_drive(plant) -> None:
    phase = default_phase(plant, Mode.DIFF, 47500.0)
    motor, drive = _running(plant, Mode.DIFF, 47500.0, 0.1, phase)
    w = motor.waves(motor.modes(motor.x), float(motor.x[9]), drive.omega)
    # shares by projection on the net wave: the counter-running rotor's is negative
    assert w.stator_share > 1.0
    same = motor.waves(*_dual_state(plant))
    assert 0.0 <= same.stator_share <= 1.0


def _dual_state(plant):
    phase = default_phase(plant, Mode.DUAL, 47500.0)
    motor, drive = _running(plant, Mode.DUAL, 47500.0, 0.1, phase)
    return motor.modes(motor.x), float(motor.x[9]), drive.omega


def test_an_undriven_vibrators_rounding_noise_is_no_share_of_the_contact() -> None:
    # An implicit integrator leaves an undriven vibrator's modes at rounding noise; taken
    # as a share of the contact, that noise set the layer's second side and a damping of
    # order P (1 - share) / |q|^2, and Radau (rtol 1e-8) took 627 000 evaluations over
    # these 50 ms. As one vibrator's share it takes a few hundred.
    from scipy.integrate import solve_ivp

    from usmdrive.plant.motor import Ix

    plant = params.load().plant
    drive = ideal_drive(Mode.STAT, 47500.0, 300.0)._replace(load_torque=0.1)
    motor = Motor(plant)
    for _ in range(50):
        motor.advance(0.01, drive)
    assert not motor.x[4:8].any()  # the emulator's own integrator keeps them at 0
    x0 = motor.x.copy()
    x0[4:8] = [-1.2e-16, 1.2e-17, -4.3e-16, -1.0e-16]
    waves = motor.waves(motor.modes(x0), float(x0[Ix.ANGLE]), drive.omega)
    assert waves.stator_share == 1.0
    reference = Motor(plant)
    sol = solve_ivp(lambda t, x: reference.rhs(t, x, drive), (0.0, 0.05), x0,
                    method="Radau", rtol=1e-8, atol=1e-13, max_step=0.005)
    assert sol.status == 0
    assert sol.nfev < 5000, sol.nfev
    assert sol.y[8, -1] == pytest.approx(motor.x[8], rel=1e-6)
