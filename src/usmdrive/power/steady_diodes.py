"""Dead-time diodes of the periodic steady state, from the network's exact periodic current.

While a leg is dead its body diodes follow the sign of the primary current at each
clock tick (the switch-exact chain's rule). :meth:`EnvelopeChain.solve` wants the
periodic steady state, so the current that decides a dead tick is the periodic solution
of the channel's envelope network driven by the bridge levels themselves (and the
motional current, a held phasor). The network is linear, so that current at the start
of every dead tick is affine in the dead ticks' levels::

    i = a + G f

where ``f_t`` is the part of dead tick ``t`` spent on the diodes of a negative current
(0 or 1 in a single period), ``a`` the current with every dead tick on the positive
diodes and ``G`` the periodic response to moving one tick to the other diode. ``G``
depends only on the lag between two ticks (the periodic Green's function of the
network, :meth:`SteadyDiodes.kernel`), so it is a gather from one table per period.

Where the current meets zero close to a tick's start, the switch-exact chain has no
single periodic pattern: a tick's diode moves the network, the network moves the tick's
current a period later, and the tick alternates from period to period (a limit cycle of
a few periods), or a current the diode drives to zero chatters about it tick by tick.
What the plant sees is the mean over that cycle, and by linearity that is the periodic
response to the mean levels. So ``f`` is taken as the share of periods (or of a
chattering stretch) on the negative diodes: with the current at a tick's start spread
evenly over one tick's step ``delta = kappa |v_neg - v_pos|`` about its mean,

    f_t = clip(1/2 - i_t / delta_t, 0, 1)

which is the tick rule wherever ``|i_t| >= delta_t / 2``. Measured against the
switch-exact chain's own cycle-mean pattern (DUAL at 47.5 kHz, 20-37.5 % amplitude) the
shares it gives agree to within 0.06, and a chattering stretch holds the bridge at the
back voltage, as the chain does on average. The fixed point is found by semismooth
Newton steps on the ticks whose share is free (a piecewise-linear system); see
docs/power.md for the figures.
"""

from __future__ import annotations

import math

import numpy as np

from usmdrive.power.bridge import BridgeLayout
from usmdrive.power.modal import ROW_IL, ModalNetwork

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
        self._kernels: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._motional: dict[float, complex] = {}
        # keyed by the layout's id, which stays unique while the entry holds the layout
        self._layouts: dict[int, tuple[BridgeLayout, np.ndarray, np.ndarray, np.ndarray,
                                       np.ndarray]] = {}
        self._last: dict[int, tuple[BridgeLayout, np.ndarray]] = {}

    def kernel(self, ticks: int) -> tuple[np.ndarray, np.ndarray]:
        """Periodic primary current after one tick of 1 V, and its running sum.

        Parameters
        ----------
        ticks : int
            Period, clock ticks.

        Returns
        -------
        (rho, cumulative)
            ``rho[d]`` (A): the periodic current ``d`` ticks after the end of a 1 V tick
            repeated every period, ``d = 0 .. ticks - 1``; ``cumulative[k]`` is
            ``rho[:k].sum()`` (``ticks + 1`` entries).
        """
        hit = self._kernels.get(ticks)
        if hit is not None:
            return hit
        m = self.modal
        lam = m.lam
        # a tick's modal kick, carried d ticks on and summed over all earlier periods
        kick = m.vec[ROW_IL] * m.beta_u * np.expm1(lam) / lam / -np.expm1(lam * ticks)
        lags = np.arange(ticks, dtype=float)
        # einsum, not a BLAS product: OpenBLAS would wake its threads for this, and their
        # spinning slowed the whole engine by a third on a shared two-core machine
        rho = np.einsum("dm,m->d", np.exp(np.outer(lags, lam)), kick).real
        out = (rho, np.concatenate(([0.0], np.cumsum(rho))))
        if len(self._kernels) >= KERNEL_CACHE:
            self._kernels.clear()
        self._kernels[ticks] = out
        return out

    def _prepared(self, layout: BridgeLayout) -> tuple[np.ndarray, np.ndarray, np.ndarray,
                                                       np.ndarray]:
        """``(a_pos, G, delta, turn)`` of a layout (cached).

        ``a_pos`` (A) is the periodic current at each dead tick's start with every dead
        tick on its positive-current level, ``G`` (A per share) the change of those
        currents per dead tick moved to its negative-current level, ``delta`` (A) one
        tick's step between the two levels through the loop inductance, ``turn`` the
        phasor ``e^{jθ}`` at each dead tick's start.
        """
        hit = self._layouts.get(id(layout))
        if hit is not None:
            return hit[1], hit[2], hit[3], hit[4]
        ticks = round(float(layout.length.sum()))
        rho, cum = self.kernel(ticks)
        dead = layout.dead_pieces
        tau = layout.start[dead].astype(int)  # dead tick starts
        fixed = np.ones(len(layout.start), bool)
        fixed[dead] = False
        start = layout.start[fixed].astype(int)
        length = layout.length[fixed].astype(int)
        # current at tau from each fixed piece [s, s + l): lags (tau - u - 1) mod N for u
        # in the piece, consecutive lags (they would wrap past 0 only for a tau inside it)
        hi = (tau[:, None] - start[None, :] - 1) % ticks
        per_volt = cum[hi + 1] - cum[hi + 1 - length[None, :]]
        # and from each dead tick (one lag each)
        tick = rho[(tau[:, None] - tau[None, :] - 1) % ticks]
        a_pos = np.einsum("tp,p->t", per_volt, layout.source_pos[fixed]) + \
            np.einsum("ts,s->t", tick, layout.source_pos[dead])
        step = layout.source_neg[dead] - layout.source_pos[dead]
        g = tick * step[None, :]
        delta = self.kappa * np.abs(step)
        turn = np.exp((2j * math.pi / ticks) * tau)
        if len(self._layouts) >= LAYOUT_CACHE:
            self._layouts.clear()
        self._layouts[id(layout)] = (layout, a_pos, g, delta, turn)
        return a_pos, g, delta, turn

    def _motional_current(self, omega: float) -> complex:
        """Primary current phasor per ampere of motional current, periodic, 1 (cached)."""
        hit = self._motional.get(omega)
        if hit is None:
            hit = complex(self.modal.motional_response(omega)[ROW_IL])
            self._motional[omega] = hit
        return hit

    def shares(self, layout: BridgeLayout, motional: complex, omega: float,
               guess: np.ndarray | None = None, per_volt: complex = 0j) -> np.ndarray:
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
        dead = layout.dead_pieces
        if not len(dead):
            return np.zeros(0)
        a_pos, g, delta, turn = self._prepared(layout)
        primary = self._motional_current(omega)
        if per_volt != 0j:
            # the fundamental is linear in the shares, and so is the current it draws
            fundamental = layout.weight[:, 0]
            step = (layout.source_neg[dead] - layout.source_pos[dead]) * fundamental[dead]
            motional = motional + per_volt * complex(layout.source_pos @ fundamental)
            g = g + np.outer(primary * per_volt * turn, step).real
        a = a_pos + (primary * motional * turn).real
        # the last fixed point of these registers starts closer than any rule: the engine
        # solves them again as the motor's current moves
        if self.has_shares(layout):
            f = self._last[id(layout)][1]
        elif guess is not None:
            f = np.clip(guess, 0.0, 1.0)
        else:
            f = (a < 0.0).astype(float)
        f, settled = _fixed_point(a, g, delta, f)
        if not settled:
            # the fixed point is unique as far as measured (random starts agree to 1e-13),
            # so another start only changes how it is reached
            f, settled = _fixed_point(a, g, delta, np.full(len(f), 0.5))
        if settled:  # an unconverged answer must not start the next solves
            self.remember(layout, f)
        return f

    def has_shares(self, layout: BridgeLayout) -> bool:
        """A fixed point of ``layout`` is known (it starts the next :meth:`shares`)."""
        last = self._last.get(id(layout))
        return last is not None and last[0] is layout

    def remember(self, layout: BridgeLayout, f: np.ndarray) -> None:
        """Keep ``f`` (shares per dead tick) as the known fixed point of ``layout``."""
        if len(self._last) >= LAYOUT_CACHE:
            self._last.clear()
        self._last[id(layout)] = (layout, f)

    def decide(self, layout: BridgeLayout, motional: complex, omega: float,
               guess: np.ndarray | None = None,
               per_volt: complex = 0j) -> tuple[np.ndarray, np.ndarray]:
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
            levels[dead] += f * (layout.source_neg[dead] - layout.source_pos[dead])
            bus[dead] += f * (layout.bus_neg[dead] - layout.bus_pos[dead])
        return levels, bus

    def currents(self, layout: BridgeLayout, levels: np.ndarray, motional: complex,
                 omega: float) -> np.ndarray:
        """Periodic primary current at each dead tick's start for given levels, A.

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
        a_pos, g, _, turn = self._prepared(layout)
        drive = self._motional_current(omega) * motional
        return a_pos + (drive * turn).real + \
            np.einsum("ts,s->t", g, shares_of(layout, levels))


def shares_of(layout: BridgeLayout, levels: np.ndarray) -> np.ndarray:
    """Share of each dead tick of ``levels`` (V per piece) on the negative-current diodes."""
    dead = layout.dead_pieces
    step = layout.source_neg[dead] - layout.source_pos[dead]
    return np.divide(levels[dead] - layout.source_pos[dead], step,
                     out=np.zeros(len(dead)), where=step != 0.0)

def _fixed_point(a: np.ndarray, g: np.ndarray, delta: np.ndarray,
                 f: np.ndarray) -> tuple[np.ndarray, bool]:
    """Solve ``f = clip(1/2 - (a + G f) / delta, 0, 1)`` from ``f`` (semismooth Newton).

    The free ticks (share strictly inside 0..1) take the Newton step of their linear
    equations, the others jump to their bound; a step that does not shrink the residual
    is halved. The halving matters: one tick more on one diode in one half-period than
    in the other puts a mean on the bridge, which drives the magnetising inductance
    (through the loop resistance only) and moves every tick's current by about 70 mA,
    some 18 times a tick's step; undamped, whole patterns flip back and forth.

    Parameters
    ----------
    a : ndarray of float
        Current at each dead tick's start with every share 0, A.
    g : ndarray of float, shape (ticks, ticks)
        Change of those currents per unit share of each tick, A.
    delta : ndarray of float
        One tick's current step between the two diode levels, A.
    f : ndarray of float
        Shares to start from, 0..1.

    Returns
    -------
    (f, settled)
        The shares, and whether they are the fixed point (else the last iterate).
    """
    def residual(f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        want = 0.5 - (a + np.einsum("ts,s->t", g, f)) / delta
        return f - np.clip(want, 0.0, 1.0), want

    r, want = residual(f)
    norm = float(r @ r)
    for _ in range(NEWTON_STEPS):
        if np.max(np.abs(r)) <= SHARE_TOL:
            return f, True
        free = (want > 0.0) & (want < 1.0)
        step = -r
        if free.any():
            fixed = ~free
            rhs = -r[free] - np.einsum("ts,s->t", g[np.ix_(free, fixed)], step[fixed]) / delta[free]
            jac = np.eye(int(free.sum())) + g[np.ix_(free, free)] / delta[free, None]
            step[free] = np.linalg.solve(jac, rhs)
        length = 1.0
        while True:
            trial = np.clip(f + length * step, 0.0, 1.0)
            r_trial, want_trial = residual(trial)
            n_trial = float(r_trial @ r_trial)
            if n_trial < norm or length < MIN_STEP:
                break
            length *= 0.5
        f, r, want, norm = trial, r_trial, want_trial, n_trial
    return f, bool(np.max(np.abs(r)) <= SHARE_TOL)

