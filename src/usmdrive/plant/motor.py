"""The assembled motor: two vibrators, their contact, the rotor and the dynamometer brake.

State (named by :class:`Ix`): the complex envelopes of the four modes (stator A, B,
rotor A, B) as real/imaginary pairs, the rotor angular speed and angle. The input is a
:class:`Drive`: drive angular frequency, the four piezo-group voltage phasors and the
dynamometer's braking torque.

Two integrators share every equation: :meth:`Motor.step`, the fast one (modes
advanced exactly for the step with the contact damping held, first-order hold on the
voltages; rotor speed linearly implicit with the brake's set-valued friction handled
exactly, so it is stable at any step), and :meth:`Motor.rhs`, the same model as an
ODE right-hand side for a reference integration with scipy.

How the waves meet: the forward and backward waves of both vibrators are summed as
phasors (the rotor's shifted by the mounting crest offset). Their crest speeds set the
net surface speed ``|V_f| − |V_b|``; the contact geometry sees the summed displacement
``|X_f + X_b e^{j2nθ}|``. In the same-direction (DUAL) mode the phase φ decides
whether the crests of the two vibrators coincide; in the opposite-direction (DIFF)
mode the counter-running waves meet at a place fixed to the rotor, so the contact
swells and shrinks with the rotor angle θ — the speed ripple of that mode.
"""

from __future__ import annotations

import cmath
import enum
import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from usmdrive import jit
from usmdrive.params.plant import PlantParams
from usmdrive.plant import kernel
from usmdrive.plant.contact import Contact, ContactState, stator_share
from usmdrive.plant.vibrator import Vibrator, exp_foh

RPM_PER_RAD_S = 60.0 / (2.0 * math.pi)
#: amplitude below which the adaptive step judges amplitude changes absolutely, m (the
#: modes are advanced exactly, so small vibrations need no fine steps of their own)
AMPLITUDE_FLOOR_M = 1e-7
#: most the contact may undo of a vibrator's own modal damping (1)
NEGATIVE_DAMPING_SHARE = 0.5
#: largest factor by which one adaptive step may exceed the last
GROW = 2.0
#: longest adaptive step while the rotor is held at standstill, s
HELD_STEP_S = 1e-3


class Ix(enum.IntEnum):
    """Indices of the plant state vector."""

    SA_RE = 0
    SA_IM = 1
    SB_RE = 2
    SB_IM = 3
    RA_RE = 4
    RA_IM = 5
    RB_RE = 6
    RB_IM = 7
    OMEGA = 8  #: rotor angular speed, rad/s
    ANGLE = 9  #: rotor angle, rad


N_STATE = len(Ix)


class Drive(NamedTuple):
    """Inputs of the plant.

    Attributes
    ----------
    omega : float
        Drive angular frequency, rad/s.
    va, vb, vap, vbp : complex
        Voltage phasors of the piezo groups A, B (stator) and A′, B′ (rotor), V (peak).
    load_torque : float
        Braking torque of the dynamometer, N·m (≥ 0; it opposes motion).
    """

    omega: float
    va: complex
    vb: complex
    vap: complex
    vbp: complex
    load_torque: float


@dataclass(frozen=True)
class Waves:
    """The combined traveling wave seen by the contact at one instant.

    Attributes
    ----------
    speed : float
        Net crest surface speed ``|V_f| − |V_b|``, m/s.
    amplitude : float
        Summed displacement amplitude at the contact, m.
    stator_share : float
        Fraction of the contact power drawn from the stator (the rest from the rotor):
        its signed projection on the net wave, above 1 when the rotor's wave runs
        against it (DIFF).
    stator_amplitude, rotor_amplitude : float
        Each vibrator's traveling-wave amplitude ``max(|W_f|, |W_b|)``, m.
    """

    speed: float
    amplitude: float
    stator_share: float
    stator_amplitude: float
    rotor_amplitude: float


@dataclass(frozen=True)
class Outputs:
    """What the bench and the power chain read from the plant.

    Attributes
    ----------
    speed_rad_s : float
        Rotor angular speed, rad/s (signed).
    shaft_torque_nm : float
        Torque the dynamometer applies, N·m (its reading).
    power_w : float
        Mechanical output power into the brake, W.
    contact : ContactState
        The contact's force, power and zone.
    waves : Waves
        The combined wave.
    group_currents : tuple of complex
        Terminal current phasors of the four piezo groups, A.
    motional_currents : tuple of complex
        Motional branch current phasors of the four groups, A.
    contact_damping : tuple of float
        Extra modal damping the contact puts on the stator's and the rotor's modes,
        N·s/m.
    """

    speed_rad_s: float
    shaft_torque_nm: float
    power_w: float
    contact: ContactState
    waves: Waves
    group_currents: tuple[complex, complex, complex, complex]
    motional_currents: tuple[complex, complex, complex, complex]
    contact_damping: tuple[float, float] = (0.0, 0.0)

    @property
    def speed_rpm(self) -> float:
        return self.speed_rad_s * RPM_PER_RAD_S


class Motor:
    """The motor plant with its state; constants precomputed from one parameter set.

    Parameters
    ----------
    params : PlantParams
        The plant parameters.
    """

    def __init__(self, params: PlantParams) -> None:
        self.params = params
        cp = params.contact
        self.stator = Vibrator(params.stator, cp.wave_number, cp.radius_m)
        self.rotor = Vibrator(params.rotor, cp.wave_number, cp.radius_m)
        self.contact = Contact(cp)
        self.radius = cp.radius_m
        self.wave_number = cp.wave_number
        self.crest = cmath.exp(1j * math.radians(cp.crest_offset_deg))
        mech = params.mechanics
        self.inertia = mech.rotor_inertia_kg_m2
        self.viscous = mech.bearing_viscous_n_m_s
        self.bearing_friction = mech.bearing_friction_n_m
        self.breakaway_friction = mech.breakaway_friction_n_m
        self.x = np.zeros(N_STATE)
        #: largest adaptive step, s (the Gauss–Seidel coupling is stable well beyond it; in
        #: steady running the modes are exact and the rotor implicit, so 50 ms changes the
        #: plant benchmark's error against its reference, then LSODA, by less than 0.001 %)
        self.max_step = 5e-2
        #: smallest adaptive step, s
        self.min_step = 2e-5
        #: largest relative change of speed or amplitude allowed in one adaptive step
        #: (8e-3 kept the benchmark within 0.05 % of its reference, then LSODA)
        self.step_tolerance = 8e-3
        self._h = self.min_step
        self._last_drive: Drive | None = None
        #: (state, drive frequency, c_s, c_r) left by the last step for the next one
        self._damping: tuple[bytes, float, float, float] | None = None
        # the compiled kernel's copy of the above (kernel.K_*) and its parameter array,
        # packed again only when the vibrators are swapped (heating retunes them)
        self._kept = kernel.new_kept()
        self._packed: tuple[Vibrator, Vibrator, Contact, np.ndarray] | None = None
        self._drive_arrays = (np.empty(kernel.N_DRIVE), np.empty(kernel.N_DRIVE))
        #: the voltage phasors of those arrays seen as complex (packing is per call)
        self._drive_volts = tuple(kernel.drive_volts(d) for d in self._drive_arrays)
        #: the drives last packed into those arrays (a Drive is immutable: by identity)
        self._packed_drive: list[Drive | None] = [None, None]

    # ------------------------------------------------------------------ state
    def reset(self) -> None:
        """Motor at rest, vibrations decayed."""
        self.x = np.zeros(N_STATE)
        self._h = self.min_step
        self._damping = None
        self._kept = kernel.new_kept()

    # -------------------------------------------------------- compiled kernel
    def _kernel_args(self) -> tuple[np.ndarray, np.ndarray]:
        """The parameter and kept-state arrays of :mod:`usmdrive.plant.kernel`, the
        contact's half-angle warm start copied in (the reference's evaluations share it)."""
        packed = self._packed
        if (packed is None or packed[0] is not self.stator or packed[1] is not self.rotor
                or packed[2] is not self.contact):
            packed = self._packed = (self.stator, self.rotor, self.contact,
                                     kernel.pack_params(self))
        kept = self._kept
        kept[kernel.K_HALF_Y], kept[kernel.K_HALF_A] = self.contact._last_half
        return packed[3], kept

    def _kernel_done(self) -> None:
        """Hand the kernel's half-angle warm start back to the contact."""
        kept = self._kept
        self.contact._last_half = (float(kept[kernel.K_HALF_Y]), float(kept[kernel.K_HALF_A]))

    def _packed_drives(self, drive: Drive, drive_end: Drive | None
                       ) -> tuple[np.ndarray, np.ndarray]:
        """``drive`` and ``drive_end`` (default: ``drive``) as the kernel's drive arrays."""
        d0, d1 = self._drive_arrays
        packed = self._packed_drive
        if packed[0] is not drive:
            kernel.pack_drive(drive, d0, self._drive_volts[0])
            packed[0] = drive
        if drive_end is None:
            return d0, d0  # a held drive: the kernels only read the end
        if packed[1] is not drive_end:
            kernel.pack_drive(drive_end, d1, self._drive_volts[1])
            packed[1] = drive_end
        return d0, d1

    @staticmethod
    def modes(x: np.ndarray) -> tuple[complex, complex, complex, complex]:
        """The four modal envelopes (stator A, B, rotor A, B) of state ``x``, m."""
        return (
            complex(x[0], x[1]),
            complex(x[2], x[3]),
            complex(x[4], x[5]),
            complex(x[6], x[7]),
        )

    # ------------------------------------------------------------- kinematics
    def waves(
        self, q: tuple[complex, complex, complex, complex], angle: float, omega: float
    ) -> Waves:
        """The combined wave for modal envelopes ``q`` (m), rotor ``angle`` (rad) and drive
        angular frequency ``omega`` (rad/s)."""
        sa, sb, ra, rb = q
        sf = 0.5 * (sb + 1j * sa)
        sbk = 0.5 * (sb - 1j * sa)
        rf = 0.5 * (rb + 1j * ra) * self.crest
        rbk = 0.5 * (rb - 1j * ra) * self.crest
        ls, lr = self.stator.lever, self.rotor.lever
        fwd_speed = omega * abs(ls * sf + lr * rf)
        bwd_speed = omega * abs(ls * sbk + lr * rbk)
        speed = fwd_speed - bwd_speed
        amplitude = abs(sf + rf + (sbk + rbk) * cmath.exp(2j * self.wave_number * angle))
        return Waves(
            speed=speed,
            amplitude=amplitude,
            stator_share=stator_share(ls * sf, lr * rf, ls * sbk, lr * rbk),
            stator_amplitude=max(abs(sf), abs(sbk)),
            rotor_amplitude=max(abs(rf), abs(rbk)),
        )

    def _contact(self, q, angle: float, omega_rotor: float, omega: float):
        w = self.waves(q, angle, omega)
        st = self.contact.evaluate(w.speed, w.amplitude, omega_rotor * self.radius, omega,
                                   w.stator_share)
        c_s, c_r = self._damping_of(q, w, st.power_w, omega)
        return w, st, c_s, c_r

    def _damping_of(self, q, w: Waves, power_w: float, omega: float) -> tuple[float, float]:
        """Extra modal damping of stator and rotor (N·s/m) that draws the contact power
        ``power_w`` (W) from each in its share."""
        # Contact damping that draws exactly each vibrator's share of the contact power
        # from its two modes: P_i = ½ c_i ω² (|Q_A|² + |Q_B|²).
        sa, sb, ra, rb = q
        es = abs(sa) ** 2 + abs(sb) ** 2
        er = abs(ra) ** 2 + abs(rb) ** 2
        w2 = omega * omega
        p_s = power_w * w.stator_share
        p_r = power_w - p_s
        c_s = 2.0 * p_s / (w2 * es) if es > 0.0 else 0.0
        c_r = 2.0 * p_r / (w2 * er) if er > 0.0 else 0.0
        # Counter-running waves may pump one vibrator (a negative share), but where the
        # net wave nearly cancels — tiny waves ringing down after a hard stop — the shares
        # are ill-conditioned and a negative damping beyond the mode's own would make it
        # grow by itself (up to 7 µm and the rotor running backwards, seen). Running
        # values are a few per cent of the modal damping, far from the bound.
        floor = -NEGATIVE_DAMPING_SHARE
        return max(c_s, floor * self.stator.c), max(c_r, floor * self.rotor.c)

    # ------------------------------------------------------------ integrators
    def step(self, h: float, drive: Drive, drive_end: Drive | None = None) -> None:
        """Advance the state by ``h`` seconds.

        The voltages move linearly from ``drive`` to ``drive_end`` (default: held).
        """
        if jit.enabled():
            p, kept = self._kernel_args()
            kernel.motor_step(p, kept, self.x, float(h), *self._packed_drives(drive, drive_end))
            self._kernel_done()
            return
        end = drive if drive_end is None else drive_end
        x = self.x
        q = self.modes(x)
        omega_rotor = float(x[Ix.OMEGA])
        angle = float(x[Ix.ANGLE])
        omega = drive.omega
        cached = self._damping
        if cached is not None and cached[1] == omega and cached[0] == x.tobytes():
            # The contact at the end of the last step (at its new amplitudes) serves as
            # this step's damping: one contact evaluation per step instead of two.
            c_s, c_r = cached[2], cached[3]
        else:
            _, _, c_s, c_r = self._contact(q, angle, omega_rotor, omega)

        new_q = []
        # The two modes of a vibrator share their coefficients: one exponential each.
        for vib, c_extra, pairs in (
            (self.stator, c_s, ((q[0], drive.va, end.va), (q[1], drive.vb, end.vb))),
            (self.rotor, c_r, ((q[2], drive.vap, end.vap), (q[3], drive.vbp, end.vbp))),
        ):
            lam, beta = vib.coefficients(omega, c_extra)
            ez, phi1, phi2 = exp_foh(lam * h)
            bh = beta * h * vib.theta
            for qi, v0, v1 in pairs:
                new_q.append(ez * qi + bh * (phi1 * v0 + phi2 * (v1 - v0)))

        # Rotor at the new vibration amplitude (Gauss–Seidel: holding the old one is
        # unstable beyond a few envelope time constants).
        q_new = (new_q[0], new_q[1], new_q[2], new_q[3])
        w_new, angle, st, w_end = self._rotor_update(h, q_new, angle, omega_rotor, omega,
                                                     end.load_torque)
        r = self.radius
        x[0], x[1] = new_q[0].real, new_q[0].imag
        x[2], x[3] = new_q[1].real, new_q[1].imag
        x[4], x[5] = new_q[2].real, new_q[2].imag
        x[6], x[7] = new_q[3].real, new_q[3].imag
        x[Ix.OMEGA] = w_new
        x[Ix.ANGLE] = angle
        # contact power at the new rotor speed, to first order
        power = st.power_w + st.dpower_dv * r * (w_new - omega_rotor)
        c_s, c_r = self._damping_of(q_new, w_end, power, omega)
        self._damping = (x.tobytes(), omega, c_s, c_r)

    def _rotor_update(self, h: float, q: tuple[complex, complex, complex, complex],
                      angle: float, omega_rotor: float, omega: float, load_torque: float):
        """Implicit rotor step on modal envelopes ``q``: (Ω_new, angle, contact, waves).

        J Ω' = T_c(Ω) − bΩ − T_C sgn Ω, with T_c linearised about Ω0 and the Coulomb
        part (brake + bearing) resolved exactly: it holds at standstill, never drives.
        """
        waves = self.waves(q, angle, omega)
        st = self.contact.evaluate(waves.speed, waves.amplitude, omega_rotor * self.radius,
                                   omega, waves.stator_share)
        r = self.radius
        torque = r * st.force_n
        slope = r * r * st.dforce_dv
        # A stalled rotor must break away first: static friction above the running one
        # is what keeps a loaded motor stalled until the drive is well back (pull-out).
        coulomb = load_torque + (self.bearing_friction if omega_rotor != 0.0
                                 else self.breakaway_friction)
        ji = self.inertia / h
        lhs = ji - slope + self.viscous
        rhs0 = (ji - slope) * omega_rotor + torque
        if rhs0 > coulomb:
            w_new = (rhs0 - coulomb) / lhs
        elif rhs0 < -coulomb:
            w_new = (rhs0 + coulomb) / lhs
        else:
            w_new = 0.0
        angle = math.fmod(angle + 0.5 * h * (omega_rotor + w_new), 2.0 * math.pi)
        return w_new, angle, st, waves

    def step_rotor(self, h: float, drive: Drive) -> tuple[float, float]:
        """Advance only the rotor by ``h`` s on the modal envelopes in :attr:`x`.

        For a caller that integrates the modes itself (the switch-exact power chain,
        whose motional branches are the modes). Returns the contact damping of the
        stator's and the rotor's modes at the new state, N·s/m.
        """
        if jit.enabled():
            p, kept = self._kernel_args()
            d, _ = self._packed_drives(drive, None)
            c_s, c_r = kernel.motor_step_rotor(p, kept, self.x, float(h), d)
            self._damping = None
            self._kernel_done()
            return c_s, c_r
        x = self.x
        q = self.modes(x)
        omega_rotor = float(x[Ix.OMEGA])
        w_new, angle, st, waves = self._rotor_update(h, q, float(x[Ix.ANGLE]), omega_rotor,
                                                     drive.omega, drive.load_torque)
        x[Ix.OMEGA] = w_new
        x[Ix.ANGLE] = angle
        self._damping = None
        power = st.power_w + st.dpower_dv * self.radius * (w_new - omega_rotor)
        return self._damping_of(q, waves, power, drive.omega)

    def advance(self, duration: float, drive: Drive, drive_end: Drive | None = None) -> int:
        """Advance by ``duration`` seconds with adaptive steps; returns the steps taken.

        Voltages and load move linearly from ``drive`` to ``drive_end``. The step grows
        while the state barely changes (steady running) up to :attr:`max_step` and
        shrinks during transients so that no step changes the rotor speed or the wave
        amplitude by more than :attr:`step_tolerance` (relative).
        """
        end = drive if drive_end is None else drive_end
        t = 0.0
        steps = 0
        # A jump in the inputs (a load step, a new frequency) starts a transient: begin
        # it with the smallest step rather than the long one of steady running.
        h = self._h if drive == self._last_drive else self.min_step
        self._last_drive = end
        if jit.enabled():
            p, kept = self._kernel_args()
            steps, self._h = kernel.motor_advance(
                p, kept, self.x, float(duration), *self._packed_drives(drive, drive_end),
                drive_end is not None, float(h), float(self.max_step), float(self.min_step),
                float(self.step_tolerance))
            self._kernel_done()
            return steps
        x = self.x
        d1 = drive
        while t < duration - 1e-15:
            h = min(h, duration - t)
            # each step starts where the last one ended
            d0 = d1
            d1 = _lerp(drive, end, (t + h) / duration) if drive_end is not None else drive
            w0 = x[Ix.OMEGA]
            a0 = abs(x[0]) + abs(x[1]) + abs(x[4]) + abs(x[5])
            self.step(h, d0, d1)
            steps += 1
            t += h
            change = max(
                abs(x[Ix.OMEGA] - w0) / (abs(w0) + 1.0),
                abs(abs(x[0]) + abs(x[1]) + abs(x[4]) + abs(x[5]) - a0) / (a0 + AMPLITUDE_FLOOR_M),
            )
            if change < 1e-12:
                grow = GROW
            else:
                grow = min(GROW, max(0.5, (self.step_tolerance / change) ** 0.5))
            h = min(self.max_step, max(self.min_step, h * grow))
            if x[Ix.OMEGA] == 0.0:
                # Held at standstill nothing changes until the drive breaks the rotor
                # away: short steps catch that moment instead of overshooting it.
                h = min(h, HELD_STEP_S)
        self._h = h
        return steps

    def rhs(self, t: float, x: np.ndarray, drive: Drive) -> np.ndarray:
        """Time derivative of state ``x`` under ``drive`` (same model as :meth:`step`)."""
        if jit.enabled():
            p, kept = self._kernel_args()
            dx = np.empty(N_STATE)
            d, _ = self._packed_drives(drive, None)
            kernel.motor_rhs(p, kept, np.ascontiguousarray(x, dtype=float), d, dx)
            self._kernel_done()
            return dx
        q = self.modes(x)
        omega_rotor = float(x[Ix.OMEGA])
        omega = drive.omega
        _, st, c_s, c_r = self._contact(q, float(x[Ix.ANGLE]), omega_rotor, omega)
        dx = np.empty(N_STATE)
        for i, (vib, c_extra, v) in enumerate(
            (
                (self.stator, c_s, drive.va),
                (self.stator, c_s, drive.vb),
                (self.rotor, c_r, drive.vap),
                (self.rotor, c_r, drive.vbp),
            )
        ):
            lam, beta = vib.coefficients(omega, c_extra)
            d = lam * q[i] + beta * vib.theta * v
            dx[2 * i] = d.real
            dx[2 * i + 1] = d.imag
        torque = self.radius * st.force_n - self.viscous * omega_rotor
        coulomb = drive.load_torque + (self.bearing_friction if omega_rotor != 0.0
                                       else self.breakaway_friction)
        if omega_rotor > 0.0:
            torque -= coulomb
        elif omega_rotor < 0.0:
            torque += coulomb
        elif abs(torque) <= coulomb:
            torque = 0.0
        else:
            torque -= math.copysign(coulomb, torque)
        dx[Ix.OMEGA] = torque / self.inertia
        dx[Ix.ANGLE] = omega_rotor
        return dx

    # ----------------------------------------------------------------- outputs
    def outputs(self, drive: Drive, x: np.ndarray | None = None) -> Outputs:
        """Measurements of state ``x`` (default: the current state) under ``drive``."""
        x = self.x if x is None else x
        if jit.enabled():
            return self._kernel_outputs(drive, x)
        q = self.modes(x)
        omega_rotor = float(x[Ix.OMEGA])
        omega = drive.omega
        w, st, c_s, c_r = self._contact(q, float(x[Ix.ANGLE]), omega_rotor, omega)
        coulomb = drive.load_torque
        if omega_rotor != 0.0:
            shaft = math.copysign(coulomb, omega_rotor)
        else:
            drive_torque = self.radius * st.force_n
            shaft = max(-coulomb, min(coulomb, drive_torque))
        vols = (drive.va, drive.vb, drive.vap, drive.vbp)
        vibs = (self.stator, self.stator, self.rotor, self.rotor)
        group = tuple(v.group_current(omega, u, qi) for v, u, qi in zip(vibs, vols, q, strict=True))
        motional = tuple(v.motional_current(omega, qi) for v, qi in zip(vibs, q, strict=True))
        return Outputs(
            speed_rad_s=omega_rotor,
            shaft_torque_nm=shaft,
            power_w=shaft * omega_rotor,
            contact=st,
            waves=w,
            group_currents=group,  # type: ignore[arg-type]
            motional_currents=motional,  # type: ignore[arg-type]
            contact_damping=(c_s, c_r),
        )


    def _kernel_outputs(self, drive: Drive, x: np.ndarray) -> Outputs:
        """:meth:`outputs` by the kernel."""
        p, kept = self._kernel_args()
        d, _ = self._packed_drives(drive, None)
        out = np.empty(kernel.N_OUTPUTS)
        kernel.motor_outputs(p, kept, np.ascontiguousarray(x, dtype=float), d, out)
        self._kernel_done()
        v = out.tolist()
        c, w, g, m = kernel.O_CONTACT, kernel.O_WAVES, kernel.O_GROUP, kernel.O_MOTIONAL
        return Outputs(
            speed_rad_s=v[0],
            shaft_torque_nm=v[1],
            power_w=v[2],
            contact=ContactState(*v[c:c + 5]),
            waves=Waves(*v[w:w + 5]),
            group_currents=tuple(complex(v[g + 2 * i], v[g + 2 * i + 1]) for i in range(4)),  # type: ignore[arg-type]
            motional_currents=tuple(complex(v[m + 2 * i], v[m + 2 * i + 1]) for i in range(4)),  # type: ignore[arg-type]
            contact_damping=(v[kernel.O_DAMPING], v[kernel.O_DAMPING + 1]),
        )


def _lerp(a: Drive, b: Drive, f: float) -> Drive:
    """Drive ``f`` of the way from ``a`` to ``b`` (frequency included)."""
    g = 1.0 - f
    return Drive(
        g * a.omega + f * b.omega,
        g * a.va + f * b.va,
        g * a.vb + f * b.vb,
        g * a.vap + f * b.vap,
        g * a.vbp + f * b.vbp,
        g * a.load_torque + f * b.load_torque,
    )
