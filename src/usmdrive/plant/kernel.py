"""The envelope plant compiled: :class:`~usmdrive.plant.motor.Motor`'s step over plain arrays.

The Python classes (:mod:`usmdrive.plant.motor`, :mod:`usmdrive.plant.vibrator`,
:mod:`usmdrive.plant.contact`) are the reference; this module repeats their arithmetic
function for function and in the same order of operations, so that the two give the
same trajectory and a change to the reference ports line by line. Each function names
the one it mirrors: ``vibrator_coefficients`` is ``Vibrator.coefficients``,
``contact_distributed`` is ``Contact._distributed``, ``motor_step`` is ``Motor.step``.

Three plain arrays carry everything:

- ``p``, the parameters (:func:`pack_params`; indices ``S_*`` stator, ``R_*`` rotor,
  ``C_*`` contact, the rest motor);
- ``x``, the motor's state vector (:class:`~usmdrive.plant.motor.Ix`), changed in place;
- ``k``, what the reference keeps between calls (indices ``K_*``): the contact damping
  left by the last step with the state it belongs to, and the last solution of the
  contact half-angle equation (its warm start).

A drive is a length-10 array (:func:`pack_drive`): ω (rad/s), the four voltage phasors
as real/imaginary pairs (V), the load torque (N·m).
"""

from __future__ import annotations

import cmath
import math

import numpy as np

from usmdrive import jit
from usmdrive.plant import contact, vibrator

# ---------------------------------------------------------------- parameter layout
#: offsets of a vibrator's block in ``p``: modal mass kg, stiffness N/m, damping N·s/m,
#: force factor N/V, clamped capacitance F, lever (1)
V_M, V_K, V_C, V_THETA, V_C0, V_LEVER = 0, 1, 2, 3, 4, 5
#: start of the stator's and the rotor's block
STATOR, ROTOR = 0, 6
C_POINT = 12  #: 1.0 for the point contact (Mashimo & Terashima), 0.0 distributed
C_MU = 13  #: friction coefficient at rest (1)
C_V_MU = 14  #: friction rate speed, m/s
C_KN = 15  #: normal stiffness, N/m³
C_KT = 16  #: tangential stiffness, N/m³
C_V_G = 17  #: layer rate speed, m/s
C_RING = 18  #: 2 R w, m²
C_PRELOAD = 19  #: N
C_P_MEAN = 20  #: Pa
M_RADIUS = 21  #: contact radius, m
M_WAVE_NUMBER = 22  #: wavelengths around the ring
M_CREST_RE, M_CREST_IM = 23, 24  #: mounting crest offset as a unit phasor
M_INERTIA = 25  #: kg·m²
M_VISCOUS = 26  #: bearing viscous friction, N·m·s
M_BEARING = 27  #: running bearing friction, N·m
M_BREAKAWAY = 28  #: breakaway friction, N·m
#: the exponents 2 and ½ of the reference's ``**``, read at run time: with a constant
#: exponent LLVM turns pow(x, 2) into x·x and pow(x, ½) into sqrt(x), which round
#: differently from the libm pow that CPython and numpy call
E_TWO, E_HALF = 29, 30
N_PARAMS = 31

# ------------------------------------------------------------ kept-state layout
K_CACHED = 0  #: 1.0 when the damping below belongs to the state in K_X
K_OMEGA = 1  #: drive angular frequency of that damping, rad/s
K_C_S, K_C_R = 2, 3  #: contact damping of stator and rotor, N·s/m
K_HALF_Y, K_HALF_A = 4, 5  #: last (y, a) of the half-angle equation
K_X = 6  #: start of the state the damping belongs to (10 values)
N_KEPT = 16

N_DRIVE = 10
N_STATE = 10
#: ``motor_outputs``' array: speed, shaft torque, power (3); contact force, power,
#: slope, half angle, power slope (5); waves speed, amplitude, stator share, stator and
#: rotor amplitude (5); contact damping c_s, c_r (2); group currents (8) and motional
#: currents (8) as real/imaginary pairs
O_CONTACT, O_WAVES, O_DAMPING, O_GROUP, O_MOTIONAL = 3, 8, 13, 15, 23
N_OUTPUTS = 31

AMPLITUDE_FLOOR_M = 1e-7
NEGATIVE_DAMPING_SHARE = 0.5
GROW = 2.0
HELD_STEP_S = 1e-3


def pack_vibrator(p: np.ndarray, base: int, vib) -> None:
    """Write vibrator ``vib``'s constants into ``p`` at ``base`` (STATOR or ROTOR)."""
    p[base + V_M] = vib.m
    p[base + V_K] = vib.k
    p[base + V_C] = vib.c
    p[base + V_THETA] = vib.theta
    p[base + V_C0] = vib.c0
    p[base + V_LEVER] = vib.lever


def pack_params(motor) -> np.ndarray:
    """The parameter array of ``motor`` (a :class:`~usmdrive.plant.motor.Motor`)."""
    from usmdrive.params.plant import ContactModel

    p = np.zeros(N_PARAMS)
    pack_vibrator(p, STATOR, motor.stator)
    pack_vibrator(p, ROTOR, motor.rotor)
    c = motor.contact
    p[C_POINT] = 1.0 if c.model is ContactModel.POINT else 0.0
    p[C_MU] = c._mu
    p[C_V_MU] = c._v_mu
    p[C_KN] = c._kn
    p[C_KT] = c._kt
    p[C_V_G] = c._v_g
    p[C_RING] = c._ring
    p[C_PRELOAD] = c._preload
    p[C_P_MEAN] = c._p_mean
    p[M_RADIUS] = motor.radius
    p[M_WAVE_NUMBER] = motor.wave_number
    p[M_CREST_RE] = motor.crest.real
    p[M_CREST_IM] = motor.crest.imag
    p[M_INERTIA] = motor.inertia
    p[M_VISCOUS] = motor.viscous
    p[M_BEARING] = motor.bearing_friction
    p[M_BREAKAWAY] = motor.breakaway_friction
    p[E_TWO] = 2.0
    p[E_HALF] = 0.5
    return p


def drive_volts(out: np.ndarray) -> np.ndarray:
    """The four voltage phasors of drive array ``out`` as a complex view of it."""
    return out[1:9].view(np.complex128)


def pack_drive(d, out: np.ndarray, volts: np.ndarray | None = None) -> np.ndarray:
    """Write drive ``d`` (a :class:`~usmdrive.plant.motor.Drive`) into ``out``; return it.

    ``volts`` is :func:`drive_volts` of ``out``, when the caller keeps it (storing
    complex numbers into it is several times faster than splitting them).
    """
    omega, va, vb, vap, vbp, load = d
    if volts is None:
        volts = drive_volts(out)
    out[0] = omega
    volts[0] = va
    volts[1] = vb
    volts[2] = vap
    volts[3] = vbp
    out[9] = load
    return out


# ---------------------------------------------------------------------- vibrator
#: ``e^z``, φ1 and φ2 of the exponential integrator: the reference's own function
exp_foh = jit.njit(vibrator.exp_foh)


@jit.njit
def vibrator_coefficients(p: np.ndarray, o: int, omega: float, c_contact: float
                          ) -> tuple[complex, complex]:
    """``(λ, β)`` of the vibrator at ``o`` (``Vibrator.coefficients``)."""
    m = p[o + V_M]
    c = p[o + V_C] + c_contact
    den = complex(c, 2.0 * omega * m)
    return -complex(p[o + V_K] - m * omega * omega, omega * c) / den, 1.0 / den


@jit.njit
def vibrator_group_current(p: np.ndarray, o: int, omega: float, voltage: complex,
                           amplitude: complex) -> complex:
    """Terminal current phasor of a piezo group, A (``Vibrator.group_current``)."""
    return 1j * omega * (p[o + V_C0] * voltage + p[o + V_THETA] * amplitude)


@jit.njit
def vibrator_motional_current(p: np.ndarray, o: int, omega: float, amplitude: complex
                              ) -> complex:
    """Motional branch current phasor, A (``Vibrator.motional_current``)."""
    return 1j * omega * p[o + V_THETA] * amplitude


# ----------------------------------------------------------------------- contact
# The contact's pure scalar functions compile as they are (a ``guess`` outside (0, π)
# stands for none, as the reference's warm start (-1, -1) does).
contact_half_angle = jit.njit(contact.contact_half_angle)
contact_mean_slip = jit.njit(contact._mean_slip)
contact_primitive = jit.njit(contact._primitive)
contact_series_stiffening = jit.njit(contact.series_stiffening)
contact_stator_share = jit.njit(contact.stator_share)


@jit.njit
def contact_pressure(p: np.ndarray, k: np.ndarray, xi: float) -> tuple[float, float, float]:
    """``(p1, p0, a)`` for wave amplitude ``xi`` (``Contact.pressure``; its warm start in
    ``k``)."""
    p1 = p[C_KN] * max(xi, 0.0)
    if p1 <= 0.0:
        return 0.0, p[C_P_MEAN], math.pi
    if p[C_PRELOAD] >= math.pi * p[C_RING] * p1:
        return p1, p[C_P_MEAN], math.pi
    y = p[C_PRELOAD] / (p[C_RING] * p1)
    if y == k[K_HALF_Y]:
        a = k[K_HALF_A]
    else:
        a = contact_half_angle(y, k[K_HALF_A])
        k[K_HALF_Y] = y
        k[K_HALF_A] = a
    if a >= math.pi:
        return p1, p[C_P_MEAN], math.pi
    return p1, -p1 * math.cos(a), a


@jit.njit
def contact_coefficient(p: np.ndarray, slip: float) -> tuple[float, float]:
    """Friction coefficient and its slope in ``v_r`` (``Contact._coefficient``)."""
    mu = p[C_MU] * (1.0 + abs(slip) / p[C_V_MU])
    dmu = p[C_MU] / p[C_V_MU]
    return mu, -math.copysign(dmu, slip) if slip != 0.0 else 0.0


@jit.njit
def contact_point(p: np.ndarray, speed: float, v_rotor: float, g: float, a: float
                  ) -> tuple[float, float, float, float, float]:
    """Point contact of Mashimo & Terashima (``Contact._point``)."""
    conductance = g * p[C_RING] * a
    slip = speed - v_rotor
    mu, dmu_dv = contact_coefficient(p, slip)
    limit = mu * p[C_PRELOAD]
    f = conductance * slip
    slope = -conductance
    if f > limit:
        f, slope = limit, dmu_dv * p[C_PRELOAD]
    elif f < -limit:
        f, slope = -limit, -dmu_dv * p[C_PRELOAD]
    return f, f * speed, slope, a, slope * speed


@jit.njit
def contact_distributed(p: np.ndarray, speed: float, v_rotor: float, g: float, p1: float,
                        p0: float, a: float, fraction: float
                        ) -> tuple[float, float, float, float, float]:
    """Distributed contact of Dong & Xu (``Contact._distributed``)."""
    slip, dslip_dv = contact_mean_slip(speed, v_rotor, a)
    mu, dmu_dv = contact_coefficient(p, slip)
    dmu_dv *= dslip_dv
    stiffening, dstiff = contact_series_stiffening(slip / p[C_V_G], fraction)
    dg_dv = -g / p[C_V_G] * dstiff * dslip_dv
    g *= stiffening
    ca = math.cos(a)
    alpha = g * speed - mu * p1
    beta = g * v_rotor + mu * p0
    gamma = g * speed + mu * p1
    delta = g * v_rotor - mu * p0
    # the reference's list of cuts, sorted: at most 0, a and two stick/slip boundaries
    cuts = np.empty(4)
    cuts[0] = 0.0
    cuts[1] = a
    n = 2
    for j in range(2):
        num, den = (beta, alpha) if j == 0 else (delta, gamma)
        if den != 0.0 and abs(num) <= abs(den):
            c = num / den
            if ca < c < 1.0:
                cuts[n] = math.acos(c)
                n += 1
    for i in range(1, n):  # insertion sort: the same order as list.sort
        v = cuts[i]
        j = i - 1
        while j >= 0 and cuts[j] > v:
            cuts[j + 1] = cuts[j]
            j -= 1
        cuts[j + 1] = v
    force = 0.0
    power = 0.0
    slope = 0.0
    pslope = 0.0
    slip_force = 0.0
    slip_power = 0.0
    elastic_force = 0.0
    elastic_power = 0.0
    prev = contact_primitive(cuts[0])
    for i in range(n - 1):
        s1 = cuts[i]
        s2 = cuts[i + 1]
        cur = contact_primitive(s2)
        if s2 - s1 <= 0.0:
            prev = cur
            continue
        cm = math.cos(0.5 * (s1 + s2))
        if alpha * cm - beta >= 0.0:
            coef_c, coef_0, linear, sign = mu * p1, mu * p0, False, 1.0
        elif gamma * cm - delta <= 0.0:
            coef_c, coef_0, linear, sign = -mu * p1, -mu * p0, False, -1.0
        else:
            coef_c, coef_0, linear, sign = g * speed, -g * v_rotor, True, 0.0
        i0 = cur[0] - prev[0]
        i1 = cur[1] - prev[1]
        i2 = cur[2] - prev[2]
        force += coef_c * i1 + coef_0 * i0
        power += coef_c * i2 + coef_0 * i1
        if linear:
            slope -= g * i0
            pslope -= g * i1
            elastic_force += speed * i1 - v_rotor * i0
            elastic_power += speed * i2 - v_rotor * i1
        else:
            slip_force += sign * (p1 * i1 + p0 * i0)
            slip_power += sign * (p1 * i2 + p0 * i1)
        prev = cur
    slope += slip_force * dmu_dv + elastic_force * dg_dv
    pslope += slip_power * dmu_dv + elastic_power * dg_dv
    ring = p[C_RING]
    return ring * force, ring * speed * power, ring * slope, a, ring * speed * pslope


@jit.njit
def contact_evaluate_forward(p: np.ndarray, k: np.ndarray, speed: float, xi: float,
                             v_rotor: float, omega: float, fraction: float
                             ) -> tuple[float, float, float, float, float]:
    """``Contact.evaluate`` for ``speed ≥ 0`` (its non-recursive part)."""
    g = p[C_KT] / omega
    p1, p0, a = contact_pressure(p, k, xi)
    if p[C_POINT] != 0.0:
        return contact_point(p, speed, v_rotor, g, a)
    return contact_distributed(p, speed, v_rotor, g, p1, p0, a, fraction)


@jit.njit
def contact_evaluate(p: np.ndarray, k: np.ndarray, speed: float, xi: float, v_rotor: float,
                     omega: float, fraction: float
                     ) -> tuple[float, float, float, float, float]:
    """(force N, power W, dforce_dv N·s/m, half angle rad, dpower_dv W·s/m) of the
    contact; ``fraction`` is the stator's share of the crest speed (``Contact.evaluate``)."""
    if speed < 0.0:
        st = contact_evaluate_forward(p, k, -speed, xi, -v_rotor, omega, fraction)
        return -st[0], st[1], st[2], st[3], -st[4]
    return contact_evaluate_forward(p, k, speed, xi, v_rotor, omega, fraction)


# ------------------------------------------------------------------------- motor
@jit.njit
def motor_modes(x: np.ndarray) -> tuple[complex, complex, complex, complex]:
    """The four modal envelopes of state ``x``, m (``Motor.modes``)."""
    return (complex(x[0], x[1]), complex(x[2], x[3]), complex(x[4], x[5]),
            complex(x[6], x[7]))


@jit.njit
def motor_waves(p: np.ndarray, sa: complex, sb: complex, ra: complex, rb: complex,
                angle: float, omega: float) -> tuple[float, float, float, float, float]:
    """(speed m/s, amplitude m, stator share, stator and rotor amplitude m) of the
    combined wave (``Motor.waves``)."""
    crest = complex(p[M_CREST_RE], p[M_CREST_IM])
    sf = 0.5 * (sb + 1j * sa)
    sbk = 0.5 * (sb - 1j * sa)
    rf = 0.5 * (rb + 1j * ra) * crest
    rbk = 0.5 * (rb - 1j * ra) * crest
    ls, lr = p[STATOR + V_LEVER], p[ROTOR + V_LEVER]
    fwd_speed = omega * abs(ls * sf + lr * rf)
    bwd_speed = omega * abs(ls * sbk + lr * rbk)
    speed = fwd_speed - bwd_speed
    amplitude = abs(sf + rf + (sbk + rbk) * cmath.exp(2j * p[M_WAVE_NUMBER] * angle))
    return (speed, amplitude, contact_stator_share(ls * sf, lr * rf, ls * sbk, lr * rbk),
            max(abs(sf), abs(sbk)), max(abs(rf), abs(rbk)))


@jit.njit
def motor_damping_of(p: np.ndarray, sa: complex, sb: complex, ra: complex, rb: complex,
                     stator_share: float, power_w: float, omega: float
                     ) -> tuple[float, float]:
    """Extra modal damping of stator and rotor, N·s/m (``Motor._damping_of``)."""
    es = math.pow(abs(sa), p[E_TWO]) + math.pow(abs(sb), p[E_TWO])
    er = math.pow(abs(ra), p[E_TWO]) + math.pow(abs(rb), p[E_TWO])
    w2 = omega * omega
    p_s = power_w * stator_share
    p_r = power_w - p_s
    c_s = 2.0 * p_s / (w2 * es) if es > 0.0 else 0.0
    c_r = 2.0 * p_r / (w2 * er) if er > 0.0 else 0.0
    floor = -NEGATIVE_DAMPING_SHARE
    return max(c_s, floor * p[STATOR + V_C]), max(c_r, floor * p[ROTOR + V_C])


@jit.njit
def motor_contact(p: np.ndarray, k: np.ndarray, sa: complex, sb: complex, ra: complex,
                  rb: complex, angle: float, omega_rotor: float, omega: float):
    """(waves, contact, c_s, c_r) at one state (``Motor._contact``)."""
    w = motor_waves(p, sa, sb, ra, rb, angle, omega)
    st = contact_evaluate(p, k, w[0], w[1], omega_rotor * p[M_RADIUS], omega, w[2])
    c_s, c_r = motor_damping_of(p, sa, sb, ra, rb, w[2], st[1], omega)
    return w, st, c_s, c_r


@jit.njit
def motor_rotor_update(p: np.ndarray, k: np.ndarray, h: float, sa: complex, sb: complex,
                       ra: complex, rb: complex, angle: float, omega_rotor: float,
                       omega: float, load_torque: float):
    """Implicit rotor step: (Ω_new, angle, contact, waves) (``Motor._rotor_update``)."""
    waves = motor_waves(p, sa, sb, ra, rb, angle, omega)
    st = contact_evaluate(p, k, waves[0], waves[1], omega_rotor * p[M_RADIUS], omega,
                          waves[2])
    r = p[M_RADIUS]
    torque = r * st[0]
    slope = r * r * st[2]
    coulomb = load_torque + (p[M_BEARING] if omega_rotor != 0.0 else p[M_BREAKAWAY])
    ji = p[M_INERTIA] / h
    lhs = ji - slope + p[M_VISCOUS]
    rhs0 = (ji - slope) * omega_rotor + torque
    if rhs0 > coulomb:
        w_new = (rhs0 - coulomb) / lhs
    elif rhs0 < -coulomb:
        w_new = (rhs0 + coulomb) / lhs
    else:
        w_new = 0.0
    # np.fmod: numba has no math.fmod (both are the exact C fmod)
    angle = np.fmod(angle + 0.5 * h * (omega_rotor + w_new), 2.0 * math.pi)
    return w_new, angle, st, waves


@jit.njit
def _same_state(k: np.ndarray, x: np.ndarray) -> bool:
    """Whether ``x`` is bit for bit the state kept in ``k`` (the reference compares bytes)."""
    return np.array_equal(k[K_X:K_X + N_STATE].view(np.int64), x.view(np.int64))


@jit.njit
def motor_step(p: np.ndarray, k: np.ndarray, x: np.ndarray, h: float, d0: np.ndarray,
               d1: np.ndarray) -> None:
    """Advance ``x`` by ``h`` s, voltages moving linearly from ``d0`` to ``d1``
    (``Motor.step``)."""
    sa, sb, ra, rb = motor_modes(x)
    omega_rotor = x[8]
    angle = x[9]
    omega = d0[0]
    if k[K_CACHED] != 0.0 and k[K_OMEGA] == omega and _same_state(k, x):
        c_s, c_r = k[K_C_S], k[K_C_R]
    else:
        _, _, c_s, c_r = motor_contact(p, k, sa, sb, ra, rb, angle, omega_rotor, omega)

    q = (sa, sb, ra, rb)
    new_q = np.empty(4, dtype=np.complex128)
    # The two modes of a vibrator share their coefficients: one exponential each.
    for j in range(2):
        o = STATOR if j == 0 else ROTOR
        lam, beta = vibrator_coefficients(p, o, omega, c_s if j == 0 else c_r)
        ez, phi1, phi2 = exp_foh(lam * h)
        bh = beta * h * p[o + V_THETA]
        for i in range(2 * j, 2 * j + 2):
            v0 = complex(d0[1 + 2 * i], d0[2 + 2 * i])
            v1 = complex(d1[1 + 2 * i], d1[2 + 2 * i])
            new_q[i] = ez * q[i] + bh * (phi1 * v0 + phi2 * (v1 - v0))
    n_sa, n_sb, n_ra, n_rb = new_q[0], new_q[1], new_q[2], new_q[3]

    w_new, angle, st, w_end = motor_rotor_update(p, k, h, n_sa, n_sb, n_ra, n_rb, angle,
                                                 omega_rotor, omega, d1[9])
    r = p[M_RADIUS]
    x[0], x[1] = n_sa.real, n_sa.imag
    x[2], x[3] = n_sb.real, n_sb.imag
    x[4], x[5] = n_ra.real, n_ra.imag
    x[6], x[7] = n_rb.real, n_rb.imag
    x[8] = w_new
    x[9] = angle
    power = st[1] + st[4] * r * (w_new - omega_rotor)
    c_s, c_r = motor_damping_of(p, n_sa, n_sb, n_ra, n_rb, w_end[2], power, omega)
    k[K_X:K_X + N_STATE] = x
    k[K_CACHED] = 1.0
    k[K_OMEGA] = omega
    k[K_C_S] = c_s
    k[K_C_R] = c_r


@jit.njit
def motor_step_rotor(p: np.ndarray, k: np.ndarray, x: np.ndarray, h: float, d: np.ndarray
                     ) -> tuple[float, float]:
    """Advance only the rotor; the contact damping at the new state
    (``Motor.step_rotor``)."""
    sa, sb, ra, rb = motor_modes(x)
    omega_rotor = x[8]
    w_new, angle, st, waves = motor_rotor_update(p, k, h, sa, sb, ra, rb, x[9], omega_rotor,
                                                 d[0], d[9])
    x[8] = w_new
    x[9] = angle
    k[K_CACHED] = 0.0
    power = st[1] + st[4] * p[M_RADIUS] * (w_new - omega_rotor)
    return motor_damping_of(p, sa, sb, ra, rb, waves[2], power, d[0])


@jit.njit
def motor_lerp(a: np.ndarray, b: np.ndarray, f: float, out: np.ndarray) -> None:
    """Drive ``f`` of the way from ``a`` to ``b`` into ``out`` (``motor._lerp``)."""
    g = 1.0 - f
    out[0] = g * a[0] + f * b[0]
    for i in range(1, 9, 2):
        v = g * complex(a[i], a[i + 1]) + f * complex(b[i], b[i + 1])
        out[i] = v.real
        out[i + 1] = v.imag
    out[9] = g * a[9] + f * b[9]


@jit.njit
def motor_advance(p: np.ndarray, k: np.ndarray, x: np.ndarray, duration: float,
                  drive: np.ndarray, end: np.ndarray, ramped: bool, h: float,
                  max_step: float, min_step: float, step_tolerance: float
                  ) -> tuple[int, float]:
    """Adaptive steps over ``duration`` s (``Motor.advance``): (steps taken, next h).

    ``ramped`` says the drive moves from ``drive`` to ``end``; otherwise it is held.
    ``h`` is the first step to try (the caller decides as the reference does).
    """
    t = 0.0
    steps = 0
    d0 = np.empty(N_DRIVE)
    d1 = drive.copy()
    while t < duration - 1e-15:
        h = min(h, duration - t)
        d0[:] = d1
        if ramped:
            motor_lerp(drive, end, (t + h) / duration, d1)
        else:
            d1[:] = drive
        w0 = x[8]
        a0 = abs(x[0]) + abs(x[1]) + abs(x[4]) + abs(x[5])
        motor_step(p, k, x, h, d0, d1)
        steps += 1
        t += h
        change = max(
            abs(x[8] - w0) / (abs(w0) + 1.0),
            abs(abs(x[0]) + abs(x[1]) + abs(x[4]) + abs(x[5]) - a0) / (a0 + AMPLITUDE_FLOOR_M),
        )
        if change < 1e-12:
            grow = GROW
        else:
            grow = min(GROW, max(0.5, math.pow(step_tolerance / change, p[E_HALF])))
        h = min(max_step, max(min_step, h * grow))
        if x[8] == 0.0:
            h = min(h, HELD_STEP_S)
    return steps, h


@jit.njit
def motor_rhs(p: np.ndarray, k: np.ndarray, x: np.ndarray, d: np.ndarray, dx: np.ndarray
              ) -> None:
    """Time derivative of ``x`` into ``dx`` (``Motor.rhs``)."""
    q = motor_modes(x)
    omega_rotor = x[8]
    omega = d[0]
    _, st, c_s, c_r = motor_contact(p, k, q[0], q[1], q[2], q[3], x[9], omega_rotor, omega)
    for i in range(4):
        o = STATOR if i < 2 else ROTOR
        lam, beta = vibrator_coefficients(p, o, omega, c_s if i < 2 else c_r)
        v = complex(d[1 + 2 * i], d[2 + 2 * i])
        dq = lam * q[i] + beta * p[o + V_THETA] * v
        dx[2 * i] = dq.real
        dx[2 * i + 1] = dq.imag
    torque = p[M_RADIUS] * st[0] - p[M_VISCOUS] * omega_rotor
    coulomb = d[9] + (p[M_BEARING] if omega_rotor != 0.0 else p[M_BREAKAWAY])
    if omega_rotor > 0.0:
        torque -= coulomb
    elif omega_rotor < 0.0:
        torque += coulomb
    elif abs(torque) <= coulomb:
        torque = 0.0
    else:
        torque -= math.copysign(coulomb, torque)
    dx[8] = torque / p[M_INERTIA]
    dx[9] = omega_rotor


@jit.njit
def motor_outputs(p: np.ndarray, k: np.ndarray, x: np.ndarray, d: np.ndarray,
                  out: np.ndarray) -> None:
    """Measurements of ``x`` under ``d`` into ``out`` (``Motor.outputs``; layout
    ``O_*``)."""
    q = motor_modes(x)
    omega_rotor = x[8]
    omega = d[0]
    w, st, c_s, c_r = motor_contact(p, k, q[0], q[1], q[2], q[3], x[9], omega_rotor, omega)
    coulomb = d[9]
    if omega_rotor != 0.0:
        shaft = math.copysign(coulomb, omega_rotor)
    else:
        drive_torque = p[M_RADIUS] * st[0]
        shaft = max(-coulomb, min(coulomb, drive_torque))
    out[0] = omega_rotor
    out[1] = shaft
    out[2] = shaft * omega_rotor
    for i in range(5):
        out[O_CONTACT + i] = st[i]
        out[O_WAVES + i] = w[i]
    out[O_DAMPING] = c_s
    out[O_DAMPING + 1] = c_r
    for i in range(4):
        o = STATOR if i < 2 else ROTOR
        u = complex(d[1 + 2 * i], d[2 + 2 * i])
        g = vibrator_group_current(p, o, omega, u, q[i])
        m = vibrator_motional_current(p, o, omega, q[i])
        out[O_GROUP + 2 * i] = g.real
        out[O_GROUP + 2 * i + 1] = g.imag
        out[O_MOTIONAL + 2 * i] = m.real
        out[O_MOTIONAL + 2 * i + 1] = m.imag


def new_kept() -> np.ndarray:
    """The kept state of a motor at rest: no damping cached, no half-angle warm start."""
    k = np.zeros(N_KEPT)
    k[K_HALF_Y] = -1.0
    k[K_HALF_A] = -1.0
    return k


def warm_up_params() -> np.ndarray:
    """Parameters of a small motor for the warm-ups (distributed contact)."""
    p = np.zeros(N_PARAMS)
    for o, lever in ((STATOR, 0.2), (ROTOR, 0.2)):
        p[o + V_M], p[o + V_K], p[o + V_C] = 0.01, 8.9e8, 5.0
        p[o + V_THETA], p[o + V_C0], p[o + V_LEVER] = 0.5, 5e-9, lever
    p[C_MU], p[C_V_MU], p[C_KN], p[C_KT], p[C_V_G] = 0.2, 1.0, 1e13, 1e12, 1.0
    p[C_RING], p[C_PRELOAD], p[C_P_MEAN] = 6e-5, 150.0, 150.0 / (6e-5 * math.pi)
    p[M_RADIUS], p[M_WAVE_NUMBER], p[M_CREST_RE] = 0.03, 9.0, 1.0
    p[M_INERTIA], p[M_VISCOUS], p[M_BEARING], p[M_BREAKAWAY] = 1e-5, 1e-5, 1e-3, 2e-3
    p[E_TWO], p[E_HALF] = 2.0, 0.5
    return p


def warm_up_drives() -> tuple[np.ndarray, np.ndarray]:
    """A drive at rest and one driving both vibrators, for the warm-ups."""
    d0 = np.zeros(N_DRIVE)
    d0[0] = 2.0 * math.pi * 47500.0
    d1 = d0.copy()
    d1[2], d1[3], d1[6], d1[7] = -150.0, 150.0, -150.0, -150.0
    return d0, d1


def _warm_up() -> None:
    """Run every kernel once on a small motor (both contact models, a ramp, a reversal)."""
    p = warm_up_params()
    d0, d1 = warm_up_drives()
    out = np.empty(N_OUTPUTS)
    for model in (0.0, 1.0):
        p[C_POINT] = model
        k = new_kept()
        x = np.zeros(N_STATE)
        motor_advance(p, k, x, 1e-3, d0, d1, True, 2e-5, 5e-2, 2e-5, 8e-3)
        motor_advance(p, k, x, 1e-3, d1, d1, False, 2e-5, 5e-2, 2e-5, 8e-3)
        motor_step(p, k, x, 1e-5, d1, d1)
        motor_step_rotor(p, k, x, 1e-5, d1)
        motor_rhs(p, k, x, d1, np.empty(N_STATE))
        motor_outputs(p, k, x, d1, out)


jit.register_warmup("usmdrive.plant.kernel", _warm_up)
