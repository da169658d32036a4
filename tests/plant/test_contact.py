"""The closed-form contact integrals against brute-force quadrature of the same law."""

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from usmdrive import params
from usmdrive.plant.contact import Contact, contact_half_angle, series_stiffening


def _quadrature(contact: Contact, speed: float, xi: float, v_r: float, omega: float,
                fraction: float = 1.0):
    cp = contact.params
    p1, p0, a = contact.pressure(xi)
    s = np.linspace(0.0, a, 200001)
    c = np.cos(s)
    p = np.maximum(p1 * c + p0, 0.0)
    g = cp.tangential_stiffness_n_per_m3 / omega
    # rate-strengthening coefficient at the zone's mean sliding speed
    slip = np.trapezoid(np.abs(speed * c - v_r), s) / a if a > 0 else abs(speed - v_r)
    mu = cp.friction_coefficient * (1.0 + slip / cp.friction_rate_speed_m_per_s)
    # rate-stiffening layer, the two vibrators' parts of its shear in series
    rate = slip / cp.layer_rate_speed_m_per_s
    g /= sum(rho / (1.0 + abs(rho) * rate) for rho in (fraction, 1.0 - fraction))
    tau = np.clip(g * (speed * c - v_r), -mu * p, mu * p)
    ring = 2.0 * cp.radius_m * cp.width_m
    force = ring * np.trapezoid(tau, s)
    power = ring * np.trapezoid(tau * speed * c, s)
    return force, power


@pytest.mark.parametrize("v_r", [-0.05, 0.0, 0.02, 0.05, 0.08, 0.12, 0.2])
@pytest.mark.parametrize("xi", [0.0, 2e-8, 3e-7, 1e-6])
@pytest.mark.parametrize("fraction", [1.0, 0.6, 1.8])
def test_distributed_contact_matches_quadrature(v_r: float, xi: float, fraction: float) -> None:
    contact = Contact(params.load().plant.contact)
    omega = 2 * math.pi * 47500
    speed = 0.1
    st = contact.evaluate(speed, xi, v_r, omega, fraction)
    force, power = _quadrature(contact, speed, xi, v_r, omega, fraction)
    assert_allclose(st.force_n, force, rtol=1e-6, atol=1e-6)
    assert_allclose(st.power_w, power, rtol=1e-6, atol=1e-7)


def test_preload_is_carried_by_the_pressure() -> None:
    cp = params.load().plant.contact
    contact = Contact(cp)
    for xi in (1e-8, 1e-7, 1e-6, 5e-6):
        p1, p0, a = contact.pressure(xi)
        s = np.linspace(0.0, a, 100001)
        load = 2 * cp.radius_m * cp.width_m * np.trapezoid(p1 * np.cos(s) + p0, s)
        assert_allclose(load, cp.preload_n, rtol=1e-6)


def test_half_angle_inverts_its_equation() -> None:
    for y in np.linspace(1e-6, math.pi - 1e-6, 50):
        a = contact_half_angle(float(y))
        assert_allclose(math.sin(a) - a * math.cos(a), y, rtol=1e-10, atol=1e-12)
    assert contact_half_angle(4.0) == math.pi


@pytest.mark.parametrize("fraction", [1.0, 0.0, 0.6, 1.8])
def test_force_slope_matches_finite_difference(fraction: float) -> None:
    contact = Contact(params.load().plant.contact)
    omega = 2 * math.pi * 47500
    for v_r in (0.01, 0.04, 0.07):
        st = contact.evaluate(0.1, 5e-7, v_r, omega, fraction)
        h = 1e-7
        up = contact.evaluate(0.1, 5e-7, v_r + h, omega, fraction)
        down = contact.evaluate(0.1, 5e-7, v_r - h, omega, fraction)
        fd = (up.force_n - down.force_n) / (2 * h)
        pd = (up.power_w - down.power_w) / (2 * h)
        assert_allclose(st.dforce_dv, fd, rtol=1e-4)
        assert_allclose(st.dpower_dv, pd, rtol=1e-4)


def test_contact_never_creates_energy() -> None:
    contact = Contact(params.load().plant.contact)
    omega = 2 * math.pi * 47500
    for v_r in np.linspace(-0.1, 0.3, 41):
        st = contact.evaluate(0.12, 4e-7, float(v_r), omega)
        # power drawn from the vibrators >= power delivered to the rotor
        assert st.power_w - st.force_n * v_r >= -1e-12


def test_point_contact_is_selectable_and_saturates() -> None:
    p = params.load().plant.contact
    import dataclasses

    from usmdrive.params import ContactModel

    contact = Contact(dataclasses.replace(p, model=ContactModel.POINT))
    st = contact.evaluate(0.1, 5e-7, 0.0, 2 * math.pi * 47500)
    mu = p.friction_coefficient * (1.0 + 0.1 / p.friction_rate_speed_m_per_s)
    assert 0 < st.force_n <= mu * p.preload_n + 1e-12
    assert contact.evaluate(0.1, 5e-7, 0.1, 2 * math.pi * 47500).force_n == pytest.approx(0.0)


def test_half_angle_from_a_warm_start_is_the_same_root() -> None:
    for y in (1e-4, 0.05, 0.7, 2.5):
        cold = contact_half_angle(y)
        for guess in (0.01, 1.0, 3.0):
            assert_allclose(contact_half_angle(y, guess), cold, rtol=1e-12)


def test_rate_strengthening_sets_the_ceiling_at_standstill() -> None:
    # Large wave, rotor held: the whole (narrow) zone slides forward at the Coulomb limit,
    # so F = mu(v_slip) F_N with v_slip = V sin(a)/a, the zone-mean surface speed.
    cp = params.load().plant.contact
    contact = Contact(cp)
    omega = 2 * math.pi * 47500
    speed, xi = 0.3, 2e-6
    st = contact.evaluate(speed, xi, 0.0, omega)
    a = st.half_angle_rad
    mu = cp.friction_coefficient * (1 + speed * math.sin(a) / a / cp.friction_rate_speed_m_per_s)
    assert_allclose(st.force_n, mu * cp.preload_n, rtol=1e-9)
    # a faster wave slides faster and so carries more
    assert contact.evaluate(2 * speed, xi, 0.0, omega).force_n > st.force_n


def test_balanced_counter_running_waves_at_standstill_exert_no_force() -> None:
    # DIFF with equal waves: no net crest speed, no slip, no force.
    contact = Contact(params.load().plant.contact)
    st = contact.evaluate(0.0, 4e-7, 0.0, 2 * math.pi * 47500)
    assert st.force_n == 0.0
    assert math.isfinite(st.dforce_dv) and st.dforce_dv <= 0.0
    assert st.power_w >= 0.0


def test_one_vibrator_driven_stiffens_the_layer_as_one() -> None:
    # an undriven vibrator's wave at rounding noise (shares within 1e-6 of 1 or 0) is no
    # second side of the layer
    for rate in (0.0, 0.5, 3.0):
        for fraction in (1.0, 0.0, 1.0 - 3e-7, 1.0 + 3e-7, 3e-7, -3e-7):
            stiffening, slope = series_stiffening(rate, fraction)
            assert (stiffening, slope) == (1.0 + rate, 1.0)


def test_two_vibrators_in_series_shear_the_layer_softer_in_the_same_direction() -> None:
    # Same direction: each side stiffens at its own, smaller rate and the compliances
    # add, so the layer is softer than one sheared at the whole rate; equal shares give
    # 1 + rate/2. Counter-running waves: the rotor's share is negative (its wave is
    # pumped), the layer is stiffer than one at the net rate, and still positive.
    rate = 3.0
    assert_allclose(series_stiffening(rate, 0.5)[0], 1.0 + rate / 2, rtol=1e-12)
    for fraction in (0.3, 0.7):
        assert 1.0 + rate / 2 <= series_stiffening(rate, fraction)[0] < 1.0 + rate
    for fraction in (1.5, 3.0, -0.5):
        assert series_stiffening(rate, fraction)[0] > 1.0 + rate
    for fraction in (0.3, 0.7, 1.5, 3.0, -0.5):
        h = 1e-6
        fd = (series_stiffening(rate + h, fraction)[0]
              - series_stiffening(rate - h, fraction)[0]) / (2 * h)
        assert_allclose(series_stiffening(rate, fraction)[1], fd, rtol=1e-6)
