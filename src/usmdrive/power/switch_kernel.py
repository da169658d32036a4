"""Compiled block kernel of the switch-exact chain: whole PWM periods by their maps.

Each channel's period is an affine map of its augmented state (``switch_exact``), valid
while every dead segment keeps the diode it was composed for. The kernel applies the
maps of the four channels period after period and stops at the first period whose
diodes might not hold, which the chain then walks event by event.

Whether the diodes hold is decided by the same criterion as the reference
(:func:`usmdrive.power.period_stack.advance_mapped_reference`): the signed currents at
the dead segments' ends above ``CURVATURE_MARGIN`` times the largest curvature row. The
kernel only evaluates it less often: the rows are linear in the state, so from a state
``a`` where they were evaluated, every row at ``x`` is within ``|row| |x - a|`` of its
value at ``a`` (``|row|`` its 1-norm, ``|x - a|`` the largest entry). Where that bound
(and the rounding of both evaluations) still leaves the criterion true, the rows are
not evaluated; otherwise they are, and ``x`` becomes the new anchor if they pass. A
period is therefore taken by its map exactly when the reference takes it (a bound
proves the criterion, it never replaces it).

Array layout of one call (``c`` channels, ``r`` check rows at most):

- ``maps`` (c, 9, 15): transposed, the period map (rows 0-8), then the real and the
  imaginary parts of the phasor rows of v_c, i_L, i_1 (rows 9-11, 12-14);
- ``checks`` (c, 2 r, 9): the check rows, then the curvature rows; ``n_rows`` (c,)
  how many of each a channel uses;
- ``bounds`` (c, 4): the largest 1-norm of a row over the network states, the constant
  and the contact voltage (columns 0-6) and the largest sum of its two accumulator
  columns, for the check rows and for the curvature rows;
- ``anchor`` (c, 11): the anchor state, the smallest check row and the largest
  curvature row there (``-inf``: no anchor yet).
"""

from __future__ import annotations

import math

import numpy as np

from usmdrive import jit

#: the dip of a function between two tick boundaries is at most max|g''| dt^2 / 8; the
#: margin asked of the boundary values is twice that
CURVATURE_MARGIN = 0.25
#: rows of a stacked map: the state map, then the phasors' real and imaginary parts
N_MAP_ROWS = 15
#: state columns a check row reads besides the two accumulators (network, 1, contact)
N_LIVE = 7
#: accumulator columns (bus charge, diode charge)
QBUS, QDIODE = 7, 8
#: rounding allowed for a 9-term dot product, relative to its 1-norm times the largest
#: entry (~4500 unit roundoffs: far above what it can lose, far below any margin)
ROUNDING = 1e-12
#: anchor columns: the state, then the smallest check row and largest curvature row
ANCHOR_G, ANCHOR_K = 9, 10


@jit.njit
def advance_mapped(
    maps: np.ndarray,
    checks: np.ndarray,
    n_rows: np.ndarray,
    bounds: np.ndarray,
    anchor: np.ndarray,
    x: np.ndarray,
    k_len: int,
    offset: int,
    period_s: float,
    phasors: np.ndarray,
    bus: np.ndarray,
) -> int:
    """Apply the channels' period maps for up to ``k_len`` periods from ``x`` (in place).

    Parameters
    ----------
    maps, checks, n_rows, bounds, anchor : ndarray
        The stacked maps (see the module's docstring); ``anchor`` is updated.
    x : ndarray (c, 9)
        Augmented states at the first period's start; on return at the start of the
        first period not taken.
    k_len : int
        Periods wanted.
    offset : int
        Row of ``phasors`` and ``bus`` the first period writes.
    period_s : float
        Length of a period, s.
    phasors : ndarray of complex (n, c, 3)
        Receives the fundamental phasors of v_c (V), i_L and i_1 (A) of every period.
    bus : ndarray (n, c)
        Receives the mean current each bridge drew from the bus in every period, A.

    Returns
    -------
    int
        Periods taken (``k_len`` unless a period's diodes might not hold).
    """
    n_ch = x.shape[0]
    n_state = x.shape[1]
    half = checks.shape[1] // 2
    y = np.empty(N_MAP_ROWS)
    for k in range(k_len):
        for c in range(n_ch):
            rows = n_rows[c]
            if rows == 0:
                continue
            # the bound: every row moved by at most its 1-norm times the state's largest move
            d_live = 0.0
            x_live = 0.0
            for j in range(N_LIVE):
                d_live = max(d_live, abs(x[c, j] - anchor[c, j]))
                x_live = max(x_live, abs(x[c, j]))
            x_live += d_live  # bounds the anchor too: both evaluations' rounding
            d_acc = max(abs(x[c, QBUS] - anchor[c, QBUS]), abs(x[c, QDIODE] - anchor[c, QDIODE]))
            x_acc = max(abs(x[c, QBUS]), abs(x[c, QDIODE])) + d_acc
            spread_g = bounds[c, 0] * (d_live + ROUNDING * x_live)
            spread_g += bounds[c, 1] * (d_acc + ROUNDING * x_acc)
            spread_k = bounds[c, 2] * (d_live + ROUNDING * x_live)
            spread_k += bounds[c, 3] * (d_acc + ROUNDING * x_acc)
            low = anchor[c, ANCHOR_G] - spread_g
            if low > CURVATURE_MARGIN * (anchor[c, ANCHOR_K] + spread_k):
                continue
            # undecided by the bound: the rows themselves
            g_min = math.inf
            k_max = 0.0
            for i in range(rows):
                g = 0.0
                q = 0.0
                for j in range(n_state):
                    g += checks[c, i, j] * x[c, j]
                    q += checks[c, half + i, j] * x[c, j]
                g_min = min(g_min, g)
                k_max = max(k_max, abs(q))
            if not g_min > CURVATURE_MARGIN * k_max:
                return k
            for j in range(n_state):
                anchor[c, j] = x[c, j]
            anchor[c, ANCHOR_G] = g_min
            anchor[c, ANCHOR_K] = k_max
        for c in range(n_ch):
            # column by column: fifteen independent sums, not a chain of dependent adds
            y[:] = 0.0
            for j in range(n_state):
                xj = x[c, j]
                for i in range(N_MAP_ROWS):
                    y[i] += maps[c, j, i] * xj
            for q in range(3):
                phasors[offset + k, c, q] = complex(y[n_state + q], y[n_state + 3 + q])
            bus[offset + k, c] = (y[QBUS] - x[c, QBUS]) / period_s
            for j in range(n_state):
                x[c, j] = y[j]
    return k_len


def _warm_up() -> None:
    """One call on a small stack (one channel, one dead row), compiling the kernel."""
    maps = np.zeros((1, 9, N_MAP_ROWS))
    maps[0, :, :9] = np.eye(9)
    checks = np.zeros((1, 2, 9))
    checks[0, 0, 5] = 1.0  # a check row reading the constant 1: always holds
    bounds = np.ones((1, 4))
    anchor = np.zeros((1, 11))
    anchor[0, ANCHOR_G] = -math.inf
    x = np.zeros((1, 9))
    x[0, 5] = 1.0
    phasors = np.zeros((2, 1, 3), complex)
    bus = np.zeros((2, 1))
    advance_mapped(maps, checks, np.ones(1, np.int64), bounds, anchor, x, 2, 0, 1e-5, phasors, bus)


jit.register_warmup("power.switch_kernel", _warm_up)
