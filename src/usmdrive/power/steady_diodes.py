"""Dead-time diodes of the periodic steady state, from the network's exact periodic current.

While a leg is dead its body diodes follow the primary current.
:meth:`EnvelopeChain.solve` wants the periodic steady state, so the current that decides
a dead tick is the periodic solution of the channel's envelope network driven by the
bridge levels themselves (and the motional current, a held phasor). The network is
linear, so that current and the primary voltage at the start of every dead tick are
affine in the dead ticks' levels::

    (i, b) = a + G f

where ``f_t`` is the share of dead tick ``t``'s level on the negative-current diodes'
side (``level = low + f (high - low)``), ``a`` the values with every dead tick on the
positive-current diodes and ``G`` the periodic response to moving one tick across. ``G``
depends only on the lag between two ticks (the periodic Green's function of the
network, :meth:`SteadyDiodes.kernel`), so it is a gather from one table per period.

Within a tick the diodes commutate where the current crosses zero (the switch-exact
chain's rule): over 10 ns the loop is an inductance between the bridge level and the
primary voltage ``b = v_c / n``, so with the current ``i`` at the tick's start and
``kappa`` a tick over the loop inductance, the share of the tick's mean level on the
negative-current diodes' side (level ``high``, the positive-current ones' ``low``) is

    below the band (b < low):   f = clip(-i / (kappa (high - b)), 0, 1)
    in the band:                f = clip((b - low - i / kappa) / (high - low), 0, 1)
    above the band (b > high):  f = clip(1 - i / (kappa (b - low)), 0, 1)

(:func:`tick_shares`). Outside the band a current that reaches zero goes on through the
other diode; inside it neither diode can carry it, the current stays at zero and the
node follows the primary, whose level is ``b``: the share is then the primary's place
in the band. Whole ticks keep the sign rule's diode only where the current clears a
whole tick's change on its diode. The fixed point ``f = F(a + G f, b(f))`` (the primary
voltage is affine in ``f`` too) is found by semismooth Newton steps on the ticks whose
share is free; see docs/power.md for the figures.
"""

from __future__ import annotations

import math

import numpy as np

from usmdrive import jit
from usmdrive.power import envelope_kernels
from usmdrive.power.bridge import BridgeLayout
from usmdrive.power.modal import ROW_IL, ROW_VC, ModalNetwork

#: Newton steps of the share fixed point (measured: 0-3 from the harmonic rule's diodes,
#: up to 11 where that rule leaves a tick of imbalance between the half-periods)
NEWTON_STEPS = 40
#: largest change of a share (1) at which the fixed point counts as found
SHARE_TOL = 1e-9
#: smallest step the line search takes before it accepts whatever the step gives
MIN_STEP = 1e-3
#: period lengths whose kernels are kept per channel (a frequency sweep visits many)
KERNEL_CACHE = 64
#: layouts whose fixed-level currents are kept per channel (a ramp visits many)
LAYOUT_CACHE = 128


class SteadyDiodes:
    """Periodic-steady-state dead-time decisions of one channel.

    Parameters
    ----------
    modal : ModalNetwork
        The channel's envelope network in its eigenbasis (time in clock ticks).
    """

    def __init__(self, modal: ModalNetwork) -> None:
        self.modal = modal
        self.kappa = modal.amps_per_volt_tick
        #: the rows the kernels give, scaled to the rule's (current A, primary voltage V)
        self._rows = np.array([1.0, 1.0 / modal.turns_ratio])
        self._kernels: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        #: per period: :meth:`kernel` scaled to the rule's rows (current, primary)
        self._scaled: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._motional: dict[float, np.ndarray] = {}
        # keyed by the layout's id, which stays unique while the entry holds the layout
        self._layouts: dict[int, tuple[BridgeLayout, np.ndarray, np.ndarray, np.ndarray]] = {}
        self._last: dict[int, tuple[BridgeLayout, np.ndarray]] = {}
        #: per layout (by id, as above): its dead ticks' levels and bus signs
        self._dead: dict[int, tuple[BridgeLayout, tuple[np.ndarray, ...]]] = {}

    def kernel(self, ticks: int) -> tuple[np.ndarray, np.ndarray]:
        """Periodic primary current and piezo voltage after one tick of 1 V, and their
        running sums.

        Parameters
        ----------
        ticks : int
            Period, clock ticks.

        Returns
        -------
        (rho, cumulative)
            ``rho[:, d]``: the periodic current (A) and piezo voltage (V) ``d`` ticks
            after the end of a 1 V tick repeated every period, ``d = 0 .. ticks - 1``;
            ``cumulative[:, k]`` is ``rho[:, :k].sum(axis=1)`` (``ticks + 1`` entries).
        """
        hit = self._kernels.get(ticks)
        if hit is not None:
            return hit
        m = self.modal
        lam = m.lam
        # a tick's modal kick, carried d ticks on and summed over all earlier periods
        kick = m.vec[[ROW_IL, ROW_VC]] * (m.beta_u * np.expm1(lam) / lam / -np.expm1(lam * ticks))
        lags = np.arange(ticks, dtype=float)
        # einsum, not a BLAS product: OpenBLAS would wake its threads for this, and their
        # spinning slowed the whole engine by a third on a shared two-core machine
        rho = np.einsum("dm,rm->rd", np.exp(np.outer(lags, lam)), kick).real
        out = (rho, np.concatenate((np.zeros((2, 1)), np.cumsum(rho, axis=1)), axis=1))
        if len(self._kernels) >= KERNEL_CACHE:
            self._kernels.clear()
        self._kernels[ticks] = out
        return out

    def _prepared(self, layout: BridgeLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(a_pos, G, turn)`` of a layout (cached).

        ``a_pos[0]`` (A) is the periodic current at each dead tick's start with every dead
        tick on its positive-current level, ``a_pos[1]`` (V) the primary voltage there;
        ``G[r]`` their change per dead tick moved to its negative-current level (per
        share); ``turn`` the phasor ``e^{jθ}`` at each dead tick's start.
        """
        hit = self._layouts.get(id(layout))
        if hit is not None:
            return hit[1], hit[2], hit[3]
        ticks = round(float(layout.length.sum()))
        rho, cum = self._scaled_kernel(ticks)
        tau = layout.start[layout.dead_pieces]  # dead tick starts
        if jit.enabled():
            a_pos, g = envelope_kernels.periodic_response(
                rho, cum, layout.start, layout.length, layout.source_pos, layout.source_neg,
                layout.dead_pieces,
            )
        else:
            a_pos, g = _periodic_response(rho, cum, layout)
        turn = np.exp((2j * math.pi / ticks) * tau)
        if len(self._layouts) >= LAYOUT_CACHE:
            self._layouts.clear()
        self._layouts[id(layout)] = (layout, a_pos, g, turn)
        return a_pos, g, turn

    def _dead_levels(self, layout: BridgeLayout) -> tuple[np.ndarray, ...]:
        """``(low, high, level_step, bus_step)`` of a layout's dead ticks (cached): the
        levels (V) with a positive / negative current, and what the negative-current
        diodes add to the level and the bus sign. The solves of one register set ask
        them every time; they are read only."""
        hit = self._dead.get(id(layout))
        if hit is not None:
            return hit[1]
        dead = layout.dead_pieces
        low, high = layout.source_pos[dead], layout.source_neg[dead]
        out = (low, high, high - low, layout.bus_neg[dead] - layout.bus_pos[dead])
        if len(self._dead) >= LAYOUT_CACHE:
            self._dead.clear()
        self._dead[id(layout)] = (layout, out)
        return out

    def _scaled_kernel(self, ticks: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`kernel` in the rule's rows (current A, primary voltage V), cached."""
        hit = self._scaled.get(ticks)
        if hit is None:
            rho, cum = self.kernel(ticks)
            if len(self._scaled) >= KERNEL_CACHE:
                self._scaled.clear()
            hit = (rho * self._rows[:, None], cum * self._rows[:, None])
            self._scaled[ticks] = hit
        return hit

    def _motional_current(self, omega: float) -> np.ndarray:
        """Primary current (A) and primary voltage (V) phasors per ampere of motional
        current, periodic (cached)."""
        hit = self._motional.get(omega)
        if hit is None:
            hit = self.modal.motional_response(omega)[[ROW_IL, ROW_VC]] * self._rows
            self._motional[omega] = hit
        return hit

    def shares(
        self,
        layout: BridgeLayout,
        motional: complex,
        omega: float,
        guess: np.ndarray | None = None,
        per_volt: complex = 0j,
    ) -> np.ndarray:
        """Share of each dead tick on the negative-current diodes in the steady state.

        Parameters
        ----------
        layout : BridgeLayout
            The bridge's pieces for its registers and bus voltage.
        motional : complex
            Motional current phasor, A.
        omega : float
            Angular frequency of the period, rad/s.
        guess : ndarray of float, optional
            Shares to start from (one per dead tick, 0..1), e.g. a cheaper rule's.
        per_volt : complex
            Motional current added per volt of the bridge's fundamental, A/V: a linear
            motional branch, whose current follows the diodes too (0 for a given current).

        Returns
        -------
        ndarray of float
            ``f`` per entry of ``layout.dead_pieces``, 0..1.
        """
        if not len(layout.dead_pieces):
            return np.zeros(0)
        a, g, low, high = self.problem(layout, motional, omega, per_volt)
        # the last fixed point of these registers starts closer than any rule: the engine
        # solves them again as the motor's current moves
        if self.has_shares(layout):
            f = self._last[id(layout)][1]
        elif guess is not None:
            f = np.clip(guess, 0.0, 1.0)
        else:
            f = (a[0] < 0.0).astype(float)
        f, settled = _fixed_point(a, g, low, high, self.kappa, f)
        if not settled:
            # the fixed point is unique as far as measured (random starts agree to 1e-13),
            # so another start only changes how it is reached
            f, settled = _fixed_point(a, g, low, high, self.kappa, np.full(len(f), 0.5))
        if settled:  # an unconverged answer must not start the next solves
            self.remember(layout, f)
        return f

    def problem(
        self, layout: BridgeLayout, motional: complex, omega: float, per_volt: complex = 0j
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The fixed-point problem :meth:`shares` solves: ``(a, G, low, high)``.

        ``a`` (shape (2, ticks)) is the periodic current (A) and primary voltage (V) at
        each dead tick's start with every share 0, ``G`` (2, ticks, ticks) their change
        per unit share, ``low`` and ``high`` each dead tick's levels with a positive /
        negative current, V. Arguments as for :meth:`shares`.
        """
        dead = layout.dead_pieces
        a_pos, g, turn = self._prepared(layout)
        primary = self._motional_current(omega)
        if jit.enabled():
            # C-ordered as the warm-up compiles them: another layout is another signature
            a, g = envelope_kernels.shares_problem(
                np.ascontiguousarray(a_pos), np.ascontiguousarray(g), turn, primary,
                complex(motional), complex(per_volt),
                layout.source_pos, layout.source_neg, dead, layout.weight[:, 0],
            )
            low, high = self._dead_levels(layout)[:2]
            return a, g, low, high
        if per_volt != 0j:
            # the fundamental is linear in the shares, and so is the current it draws
            fundamental = layout.weight[:, 0]
            step = (layout.source_neg[dead] - layout.source_pos[dead]) * fundamental[dead]
            motional = motional + per_volt * complex(layout.source_pos @ fundamental)
            g = g + np.einsum("rt,s->rts", primary[:, None] * per_volt * turn, step).real
        a = a_pos + (primary[:, None] * motional * turn).real
        return a, g, layout.source_pos[dead], layout.source_neg[dead]

    def has_shares(self, layout: BridgeLayout) -> bool:
        """A fixed point of ``layout`` is known (it starts the next :meth:`shares`)."""
        last = self._last.get(id(layout))
        return last is not None and last[0] is layout

    def remember(self, layout: BridgeLayout, f: np.ndarray) -> None:
        """Keep ``f`` (shares per dead tick) as the known fixed point of ``layout``."""
        if len(self._last) >= LAYOUT_CACHE:
            self._last.clear()
        self._last[id(layout)] = (layout, f)

    def decide(
        self,
        layout: BridgeLayout,
        motional: complex,
        omega: float,
        guess: np.ndarray | None = None,
        per_volt: complex = 0j,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Levels (V) and bus connection of every piece of ``layout`` in the steady state.

        A dead tick's level and bus connection are those of its two diodes weighted by
        its share (:meth:`shares`, which takes the same arguments); the other pieces keep
        theirs.
        """
        levels = layout.source_pos.copy()
        bus = layout.bus_pos.copy()
        dead = layout.dead_pieces
        if len(dead):
            f = self.shares(layout, motional, omega, guess, per_volt)
            _, _, level_step, bus_step = self._dead_levels(layout)
            levels[dead] += f * level_step
            bus[dead] += f * bus_step
        return levels, bus

    def currents(
        self, layout: BridgeLayout, levels: np.ndarray, motional: complex, omega: float
    ) -> np.ndarray:
        """Periodic primary current (A) and primary voltage (V) at each dead tick's start
        for given levels, shape (2, dead ticks).

        Parameters
        ----------
        layout : BridgeLayout
            The bridge's pieces.
        levels : ndarray of float
            Bridge level over each piece, V (the dead ticks' between their two diodes').
        motional : complex
            Motional current phasor, A.
        omega : float
            Angular frequency of the period, rad/s.
        """
        a_pos, g, turn = self._prepared(layout)
        drive = self._motional_current(omega)[:, None] * motional
        return a_pos + (drive * turn).real + np.einsum("rts,s->rt", g, shares_of(layout, levels))


def _periodic_response(
    rho: np.ndarray, cum: np.ndarray, layout: BridgeLayout
) -> tuple[np.ndarray, np.ndarray]:
    """``(a_pos, G)`` of ``SteadyDiodes._prepared`` by numpy gathers (the reference of
    :func:`usmdrive.power.envelope_kernels.periodic_response`)."""
    ticks = rho.shape[1]
    dead = layout.dead_pieces
    tau = layout.start[dead].astype(int)  # dead tick starts
    fixed = np.ones(len(layout.start), bool)
    fixed[dead] = False
    start = layout.start[fixed].astype(int)
    length = layout.length[fixed].astype(int)
    # response at tau to each fixed piece [s, s + l): lags (tau - u - 1) mod N for u
    # in the piece, consecutive lags (they would wrap past 0 only for a tau inside it)
    hi = (tau[:, None] - start[None, :] - 1) % ticks
    per_volt = cum[:, hi + 1] - cum[:, hi + 1 - length[None, :]]
    # and to each dead tick (one lag each)
    tick = rho[:, (tau[:, None] - tau[None, :] - 1) % ticks]
    a_pos = np.einsum("rtp,p->rt", per_volt, layout.source_pos[fixed]) + np.einsum(
        "rts,s->rt", tick, layout.source_pos[dead]
    )
    step = layout.source_neg[dead] - layout.source_pos[dead]
    return a_pos, tick * step[None, None, :]


def shares_of(layout: BridgeLayout, levels: np.ndarray) -> np.ndarray:
    """Share of each dead tick of ``levels`` (V per piece) on the negative-current diodes."""
    dead = layout.dead_pieces
    step = layout.source_neg[dead] - layout.source_pos[dead]
    return np.divide(
        levels[dead] - layout.source_pos[dead], step, out=np.zeros(len(dead)), where=step != 0.0
    )


def tick_shares(
    current: np.ndarray, primary: np.ndarray, low: np.ndarray, high: np.ndarray, kappa: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Share of a dead tick on the negative-current diodes, commutating within the tick.

    Parameters
    ----------
    current : ndarray
        Primary current at the tick's start, A.
    primary : ndarray
        Primary voltage ``v_c / n`` over the tick, V.
    low, high : ndarray
        The tick's bridge level with the diodes of a positive / negative current, V.
    kappa : float
        A tick over the loop inductance, A/V.

    Returns
    -------
    (share, d_current, d_primary)
        The unclipped share (clip it to 0..1) and its derivatives, 1/A and 1/V.
    """
    span = high - low
    below = primary < low
    above = primary > high
    # in the band neither diode holds a current at zero: the node follows the primary
    share = (primary - low - current / kappa) / span
    d_i = -1.0 / (kappa * span)
    d_b = 1.0 / span
    share, d_i, d_b = (np.broadcast_to(v, current.shape).copy() for v in (share, d_i, d_b))
    if below.any():
        rise = kappa * (high[below] - primary[below])  # the negative current's change per tick
        share[below] = -current[below] / rise
        d_i[below] = -1.0 / rise
        d_b[below] = share[below] / (high[below] - primary[below])
    if above.any():
        fall = kappa * (primary[above] - low[above])
        share[above] = 1.0 - current[above] / fall
        d_i[above] = -1.0 / fall
        d_b[above] = current[above] / (fall * (primary[above] - low[above]))
    return share, d_i, d_b


def _fixed_point(
    a: np.ndarray, g: np.ndarray, low: np.ndarray, high: np.ndarray, kappa: float, f: np.ndarray
) -> tuple[np.ndarray, bool]:
    """:func:`_fixed_point_reference`, compiled
    (:func:`usmdrive.power.envelope_kernels.fixed_point`) unless ``USMDRIVE_JIT=0``."""
    if jit.enabled():
        f, settled = envelope_kernels.fixed_point(
            np.ascontiguousarray(a), np.ascontiguousarray(g), low, high, kappa,
            np.asarray(f, float), NEWTON_STEPS, SHARE_TOL, MIN_STEP,
        )
        return f, bool(settled)
    return _fixed_point_reference(a, g, low, high, kappa, f)


def _fixed_point_reference(
    a: np.ndarray, g: np.ndarray, low: np.ndarray, high: np.ndarray, kappa: float, f: np.ndarray
) -> tuple[np.ndarray, bool]:
    """Solve ``f = clip(F(i, b), 0, 1)``, ``(i, b) = a + G f``, from ``f`` (semismooth
    Newton; ``F`` is :func:`tick_shares`).

    The free ticks (share strictly inside 0..1) take the Newton step of their equations,
    the others jump to their bound; a step that does not shrink the residual is halved.
    The halving matters: one tick more on one diode in one half-period than in the other
    puts a mean on the bridge, which drives the magnetising inductance (through the loop
    resistance only) and moves every tick's current by about 70 mA, some 18 times a
    tick's step; undamped, whole patterns flip back and forth.

    Parameters
    ----------
    a : ndarray of float, shape (2, ticks)
        Current (A) and primary voltage (V) at each dead tick's start with every share 0.
    g : ndarray of float, shape (2, ticks, ticks)
        Their change per unit share of each tick.
    low, high : ndarray of float
        Each dead tick's levels with a positive / negative current, V.
    kappa : float
        A tick over the loop inductance, A/V.
    f : ndarray of float
        Shares to start from, 0..1.

    Returns
    -------
    (f, settled)
        The shares, and whether they are the fixed point (else the last iterate).
    """

    def residual(f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        state = a + np.einsum("rts,s->rt", g, f)
        want, d_i, d_b = tick_shares(state[0], state[1], low, high, kappa)
        return f - np.clip(want, 0.0, 1.0), want, d_i, d_b

    r, want, d_i, d_b = residual(f)
    norm = float(r @ r)
    for _ in range(NEWTON_STEPS):
        if np.max(np.abs(r)) <= SHARE_TOL:
            return f, True
        free = (want > 0.0) & (want < 1.0)
        step = -r
        if free.any():
            fixed = ~free
            slope = d_i[free, None] * g[0][free] + d_b[free, None] * g[1][free]
            rhs = -r[free] + slope[:, fixed] @ step[fixed]
            jac = np.eye(int(free.sum())) - slope[:, free]
            step[free] = np.linalg.solve(jac, rhs)
        length = 1.0
        while True:
            trial = np.clip(f + length * step, 0.0, 1.0)
            r_trial, want_t, d_i_t, d_b_t = residual(trial)
            n_trial = float(r_trial @ r_trial)
            if n_trial < norm or length < MIN_STEP:
                break
            length *= 0.5
        f, r, want, d_i, d_b, norm = trial, r_trial, want_t, d_i_t, d_b_t, n_trial
    return f, bool(np.max(np.abs(r)) <= SHARE_TOL)
