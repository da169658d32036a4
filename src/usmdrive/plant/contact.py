"""Tangential contact between the two vibrating surfaces.

Both models work in the frame of the combined traveling wave, where the contact is
steady: the surface point at electrical angle ``s`` from a crest moves tangentially at
``V cos s`` and the rotor at ``v_r``. They return the tangential force on the rotor, the
power drawn from the vibrators and the force's slope in ``v_r`` (for the implicit rotor
step).

Friction law (both models): the friction layer shears elastically until its shear
stress reaches the Coulomb limit, so the local stress is
``tau = clip(g (v_s - v_r), -mu p, +mu p)`` with ``g = k_t / omega`` — the stress of a
layer of shear stiffness ``k_t`` deformed by the relative displacement amplitude
``(v_s - v_r) / omega`` of one vibration cycle. Where stator and rotor speeds are equal
(the stick point of Dong & Xu) the stress changes sign; inside the driving zone it
pushes the rotor, outside it brakes.

Rate-strengthening friction: the Coulomb coefficient rises with the sliding speed,
``mu = mu0 (1 + v_slip / v_mu)`` (polymer friction layers such as PTFE composites
slide harder the faster they slide). To keep the integrals closed form the sliding
speed is the zone mean ``v_slip = (1/a) ∫_0^a |V cos s − v_r| ds`` (the crest slip for
the point model), so ``mu`` is one number per evaluation. At stall the whole zone
slides at about the crest speed the sagging vibration still sustains, so the Coulomb
ceiling ``mu F_N`` grows with that vibration: this is what makes the stall torques of
the stator, the rotor and the dual drive differ.

Rate-stiffening layer: the shear stiffness rises with the same zone-mean sliding
speed, ``k_t (1 + v_slip / v_g)`` (a viscoelastic polymer layer is stiffer the faster
it is sheared). It bends the load curves: steep at light load, where the zone still
sticks over much of its length, flatter as it slides.

Counter-running waves (DIFF) need nothing of their own here: the motor hands over the
net crest speed of the two waves, which are locked to each other at the contact (their
relative phase there moves with the rotor angle, not with the drive cycle), so the
weaker wave only subtracts its crest speed; see :mod:`usmdrive.plant.motor`.

Pressure (distributed model): the rotor's layer of normal stiffness ``k_n`` is
indented by the wave of amplitude ``xi``: ``p(s) = k_n xi (cos s - cos a)`` on the
contact zone ``|s| < a``, with ``a`` set by the preload. When the wave is too small to
lift the rotor anywhere, contact is full: ``p(s) = p_mean + k_n xi cos s``. Either way
the pressure is affine in ``cos s``, and so is the speed, so every integral is closed
form.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

from usmdrive.params.plant import ContactModel, ContactParams


@dataclass(frozen=True)
class ContactState:
    """Result of one contact evaluation.

    Attributes
    ----------
    force_n : float
        Tangential force of the stator surface on the rotor, N (positive forward).
    power_w : float
        Power the contact draws from the vibrators, W.
    dforce_dv : float
        Slope of ``force_n`` against the rotor surface speed, N·s/m (≤ 0).
    half_angle_rad : float
        Half the contact zone in electrical angle, rad (π = full contact).
    dpower_dv : float
        Slope of ``power_w`` against the rotor surface speed, W·s/m.
    """

    force_n: float
    power_w: float
    dforce_dv: float
    half_angle_rad: float
    dpower_dv: float = 0.0


def contact_half_angle(y: float, guess: float | None = None) -> float:
    """Solve ``sin a - a cos a = y`` for the contact half angle ``a`` in (0, π].

    Parameters
    ----------
    y : float
        Preload over ``2 R w k_n xi`` (dimensionless, ≥ 0).
    guess : float, optional
        Starting point in (0, π), rad (the last solution, when the wave changes little).

    Returns
    -------
    float
        ``a`` in rad; π when ``y ≥ π`` (full contact).
    """
    if y >= math.pi:
        return math.pi
    if y <= 0.0:
        return 0.0
    # f(a) = sin a - a cos a rises monotonically from 0 to π on [0, π]; f ≈ a³/3 near 0.
    lo, hi = 0.0, math.pi
    if guess is not None and 0.0 < guess < math.pi:
        a = guess
    else:
        a = min((3.0 * y) ** (1.0 / 3.0), 0.5 * (lo + hi) if y > 1.0 else math.pi)
    for _ in range(50):
        f = math.sin(a) - a * math.cos(a) - y
        if f > 0.0:
            hi = a
        else:
            lo = a
        slope = a * math.sin(a)
        if slope > 1e-12:
            step = f / slope
            # Converged: tested before the bracket, since at the root the step rounds to
            # nothing and a = hi (or lo) would otherwise send it off to bisect.
            if abs(step) < 1e-13:
                return a - step
            nxt = a - step
        else:
            nxt = a
        if not lo < nxt < hi:
            nxt = 0.5 * (lo + hi)
        a = nxt
    return a


def _mean_slip(speed: float, v_rotor: float, a: float) -> tuple[float, float]:
    """Mean sliding speed ``(1/a) ∫_0^a |speed cos s − v_rotor| ds`` (m/s) and minus its
    slope in ``v_rotor`` (1): the sign :meth:`Contact._coefficient` expects of a slip
    ``surface − v_rotor``. Split at the stick point ``cos s = v_rotor / speed``.
    """
    if a <= 0.0:
        diff = speed - v_rotor
        return abs(diff), 1.0 if diff >= 0.0 else -1.0
    sa = math.sin(a)
    if v_rotor <= speed * math.cos(a):  # the whole zone outruns the rotor
        return (speed * sa - v_rotor * a) / a, 1.0
    if v_rotor >= speed:  # the rotor outruns the whole zone
        return (v_rotor * a - speed * sa) / a, -1.0
    st = math.acos(v_rotor / speed)  # stick point
    mean = (speed * (2.0 * math.sin(st) - sa) - v_rotor * (2.0 * st - a)) / a
    return mean, (2.0 * st - a) / a


#: a share this close to 1 or 0 is one vibrator's alone (1): the other's wave is rounding
#: noise (an undriven vibrator's modes at 1e-16 m) or a Jacobian's probe, and its side of
#: the layer is not sheared. Counted as a share, it fed that noise back through the
#: stiffness and kept it alive in an implicit integrator (Radau at rtol 1e-8 then took
#: millions of steps over the plant benchmark's load steps)
ONE_SIDED_SHARE = 1e-6


def series_stiffening(rate: float, fraction: float) -> tuple[float, float]:
    """Stiffening of the friction layer sheared by two vibrators in series (1) and its
    slope in ``rate`` (1).

    The zone's slip is the sum of the two vibrators' surface motions: each contributes
    its share ``rho_i = V_i / V`` of it (``V_i`` its signed projection on the net crest
    speed ``V``, the shares that split the contact power; ``rho_S + rho_R = 1``). Each
    vibrator's side of the layer is sheared at its own rate ``|rho_i| v_slip`` and
    stiffens at that rate; the two sides carry the same stress, so their compliances add
    with the shares as weights:
    ``1 / k = sum_i rho_i / (k_t (1 + |rho_i| v_slip / v_g))``. One vibrator driven
    (``fraction`` within :data:`ONE_SIDED_SHARE` of 1 or 0) gives the single layer
    ``k_t (1 + v_slip / v_g)`` exactly.
    Waves in the same direction (``0 < rho < 1``) give a softer layer than one sheared
    at the whole rate, softest for equal shares (``1 + rate / 2``): the droops add.
    Counter-running waves (``rho_S > 1``, ``rho_R < 0``: the stress pumps the rotor's
    wave) give a stiffer one, still positive since ``rho_S = 1 + |rho_R|``.

    Parameters
    ----------
    rate : float
        Zone-mean sliding speed over ``v_g`` (1, ≥ 0).
    fraction : float
        The stator's share ``rho_S = V_S / V`` (1): in [0, 1] for waves in the same
        direction, above 1 for counter-running ones
        (:meth:`usmdrive.plant.motor.Motor.waves`).
    """
    if abs(1.0 - fraction) <= ONE_SIDED_SHARE or abs(fraction) <= ONE_SIDED_SHARE:
        return 1.0 + rate, 1.0
    compliance = 0.0
    dcompliance = 0.0
    for rho in (fraction, 1.0 - fraction):
        part = 1.0 + abs(rho) * rate
        compliance += rho / part
        dcompliance -= rho * abs(rho) / (part * part)
    stiffening = 1.0 / compliance
    return stiffening, -dcompliance * stiffening * stiffening


def stator_share(sf: complex, rf: complex, sb: complex, rb: complex) -> float:
    """The stator's part of the net crest speed ``|sf + rf| − |sb + rb|`` (1).

    The contact stress does work on each vibrator's surface at that vibrator's own
    tangential speed, so each pays the contact power in proportion to its projection
    on the net wave: in the same direction both shares lie in [0, 1]; in opposite
    directions the stator's share exceeds 1 and the rotor's is negative — the
    stator's power drives the rotor against the rotor's own wave, which the friction
    pumps (the two vibrators work against each other). A share within
    :data:`ONE_SIDED_SHARE` of 1 or 0 is exactly that: the other vibrator's wave is
    rounding noise (an undriven one's modes at 1e-16 m), which as a share would
    reach the layer's stiffness and, through the damping split, give its modes a
    damping of order P (1 - share) / |q|^2.
    """
    fwd = sf + rf
    bwd = sb + rb
    s_part = r_part = 0.0
    if fwd != 0.0:
        s_part += (fwd.conjugate() * sf).real / abs(fwd)
        r_part += (fwd.conjugate() * rf).real / abs(fwd)
    if bwd != 0.0:
        s_part -= (bwd.conjugate() * sb).real / abs(bwd)
        r_part -= (bwd.conjugate() * rb).real / abs(bwd)
    total = s_part + r_part
    scale = abs(s_part) + abs(r_part)
    if scale <= 0.0:
        return 1.0
    # where the two cancel exactly the shares are unbounded, the power (∝ the net
    # speed) is not: keep the ratio finite
    floor = 1e-6 * scale
    if abs(total) < floor:
        total = math.copysign(floor, total)
    share = s_part / total
    if abs(1.0 - share) <= ONE_SIDED_SHARE:
        return 1.0
    if abs(share) <= ONE_SIDED_SHARE:
        return 0.0
    return share


def _primitive(s: float) -> tuple[float, float, float]:
    """∫ds, ∫cos s ds, ∫cos² s ds from 0 to s."""
    return s, math.sin(s), 0.5 * s + 0.25 * math.sin(2.0 * s)


class Contact:
    """Stator–rotor contact with precomputed constants of one parameter set.

    Parameters
    ----------
    params : ContactParams
        Contact parameters.
    """

    def __init__(self, params: ContactParams) -> None:
        self.params = params
        self.model = params.model
        self._mu = params.friction_coefficient
        self._v_mu = params.friction_rate_speed_m_per_s
        self._kn = params.normal_stiffness_n_per_m3
        self._kt = params.tangential_stiffness_n_per_m3
        self._v_g = params.layer_rate_speed_m_per_s
        # The contact ring unrolled: n wavelengths of 2π electrical radians each; an
        # electrical angle ds spans R ds of ring length, so ∫ over the ring = 2 R w ∫_0^a.
        self._ring = 2.0 * params.radius_m * params.width_m
        self._preload = params.preload_n
        self._p_mean = params.preload_n / (self._ring * math.pi)
        #: last (y, a) of the half-angle equation: a warm start, the wave changes slowly
        self._last_half: tuple[float, float] = (-1.0, -1.0)

    def pressure(self, xi: float) -> tuple[float, float, float]:
        """Contact pressure ``p(s) = p1 cos s + p0`` for wave amplitude ``xi`` (m).

        Returns
        -------
        (p1, p0, a) : tuple of float
            Pa, Pa and the contact half angle in rad.
        """
        p1 = self._kn * max(xi, 0.0)
        if p1 <= 0.0:
            return 0.0, self._p_mean, math.pi
        if self._preload >= math.pi * self._ring * p1:
            # y >= π: the wave is too small to lift the rotor anywhere (and y itself
            # would overflow for a wave rung down to nothing)
            return p1, self._p_mean, math.pi
        y = self._preload / (self._ring * p1)
        if y == self._last_half[0]:
            a = self._last_half[1]
        else:
            a = contact_half_angle(y, self._last_half[1])
            self._last_half = (y, a)
        if a >= math.pi:
            return p1, self._p_mean, math.pi
        return p1, -p1 * math.cos(a), a

    def evaluate(self, speed: float, xi: float, v_rotor: float, omega: float,
                 fraction: float = 1.0) -> ContactState:
        """Force, power and slope for crest speed ``speed`` (m/s, signed), amplitude ``xi``
        (m), rotor surface speed ``v_rotor`` (m/s) and drive angular frequency ``omega``
        (rad/s); ``fraction`` (1) is the stator's share ``V_S / V`` of the net crest
        speed (1 or 0 for one vibrator driven; see :func:`series_stiffening`). The point
        contact's layer has one stiffness, which two parts in series keep: it ignores
        ``fraction``."""
        if speed < 0.0:
            st = self.evaluate(-speed, xi, -v_rotor, omega, fraction)
            return ContactState(
                -st.force_n, st.power_w, st.dforce_dv, st.half_angle_rad, -st.dpower_dv
            )
        g = self._kt / omega
        p1, p0, a = self.pressure(xi)
        if self.model is ContactModel.POINT:
            return self._point(speed, v_rotor, g, a)
        return self._distributed(speed, v_rotor, g, p1, p0, a, fraction)

    def _point(self, speed: float, v_rotor: float, g: float, a: float) -> ContactState:
        # Mashimo & Terashima: the preload acts at the crests, where the surface moves at
        # the crest speed; the layer's shear conductance is that of the zone it replaces.
        conductance = g * self._ring * a
        slip = speed - v_rotor
        mu, dmu_dv = self._coefficient(slip)
        limit = mu * self._preload
        f = conductance * slip
        slope = -conductance
        if f > limit:
            f, slope = limit, dmu_dv * self._preload
        elif f < -limit:
            f, slope = -limit, -dmu_dv * self._preload
        return ContactState(f, f * speed, slope, a, slope * speed)

    def _coefficient(self, slip: float) -> tuple[float, float]:
        """Friction coefficient at signed sliding speed ``slip`` (m/s) and its slope in
        ``v_r`` (s/m), for ``slip = surface speed − v_r``."""
        mu = self._mu * (1.0 + abs(slip) / self._v_mu)
        dmu = self._mu / self._v_mu  # d mu / d|slip|
        return mu, -math.copysign(dmu, slip) if slip != 0.0 else 0.0

    def _distributed(
        self, speed: float, v_rotor: float, g: float, p1: float, p0: float, a: float,
        fraction: float = 1.0,
    ) -> ContactState:
        slip, dslip_dv = _mean_slip(speed, v_rotor, a)
        mu, dmu_dv = self._coefficient(slip)
        dmu_dv *= dslip_dv
        # rate-stiffening layer: shear stiffness grows with the zone's mean sliding speed,
        # each vibrator's part at its own rate, the parts in series
        stiffening, dstiff = series_stiffening(slip / self._v_g, fraction)
        dg_dv = -g / self._v_g * dstiff * dslip_dv
        g *= stiffening
        ca = math.cos(a)
        # Regime boundaries in c = cos s, where the elastic stress meets ±mu p.
        alpha = g * speed - mu * p1
        beta = g * v_rotor + mu * p0
        gamma = g * speed + mu * p1
        delta = g * v_rotor - mu * p0
        cuts = [0.0, a]
        for num, den in ((beta, alpha), (delta, gamma)):
            # only a cut with |c| <= 1 can fall inside the zone (and num/den could
            # overflow for vanishing waves)
            if den != 0.0 and abs(num) <= abs(den):
                c = num / den
                if ca < c < 1.0:
                    cuts.append(math.acos(c))
        cuts.sort()
        force = 0.0
        power = 0.0
        slope = 0.0
        pslope = 0.0
        # the parts carried at the Coulomb limit, per unit mu (for the mu(v_r) slope)
        slip_force = 0.0
        slip_power = 0.0
        # the parts carried elastically, per unit g (for the g(v_r) slope)
        elastic_force = 0.0
        elastic_power = 0.0
        prev = _primitive(cuts[0])
        for s1, s2 in itertools.pairwise(cuts):
            cur = _primitive(s2)
            if s2 - s1 <= 0.0:
                prev = cur
                continue
            cm = math.cos(0.5 * (s1 + s2))
            if alpha * cm - beta >= 0.0:  # slipping forward: Coulomb limit
                coef_c, coef_0, linear, sign = mu * p1, mu * p0, False, 1.0
            elif gamma * cm - delta <= 0.0:  # slipping backward
                coef_c, coef_0, linear, sign = -mu * p1, -mu * p0, False, -1.0
            else:  # layer shears elastically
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
                # per unit mu
                slip_force += sign * (p1 * i1 + p0 * i0)
                slip_power += sign * (p1 * i2 + p0 * i1)
            prev = cur
        # The stress is continuous across the cuts, so moving them costs nothing to first
        # order: dF/dv_r = ∂F/∂v_r + (F_slip / mu) dmu/dv_r.
        slope += slip_force * dmu_dv + elastic_force * dg_dv
        pslope += slip_power * dmu_dv + elastic_power * dg_dv
        ring = self._ring
        return ContactState(ring * force, ring * speed * power, ring * slope, a,
                            ring * speed * pslope)
