"""Compiled kernels of the envelope chain: bridge layouts and dead-time decisions.

Each kernel is the loop form of a numpy reference that stays in its own module and runs
instead with ``USMDRIVE_JIT=0``:

- :func:`fixed_point` of :func:`usmdrive.power.steady_diodes._fixed_point_reference`
  (the shares of the periodic steady state, semismooth Newton),
- :func:`periodic_response` of ``SteadyDiodes._prepared`` (the fixed-level currents and
  the Green's-function gather at the dead ticks),
- :func:`clear_of_zero` of ``EnvelopeChain._clear_of_zero`` (whether the harmonic
  rule's diodes are the periodic decision),
- :func:`shares_problem` of ``SteadyDiodes.problem`` (that problem for a motional
  current and a linear motional branch),
- :func:`harmonic_diodes` of ``EnvelopeChain._harmonic_diodes`` (the harmonic rule's
  fixed-point passes),
- :func:`bridge_pieces` of ``usmdrive.power.bridge._pieces_by_segments`` (a bridge
  layout's pieces and Fourier weights from its registers), with :func:`layout_pieces`
  of :func:`usmdrive.power.bridge._layout_pieces`.

The loops sum in another order than numpy's, so results agree with the references to
rounding (tests/power/test_envelope_kernels.py), not bit for bit; the layouts' pieces
and weights are equal to the last bit.
"""

from __future__ import annotations

import numpy as np

from usmdrive import jit


@jit.njit(error_model="numpy")
def _residual(
    a: np.ndarray,
    g: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    kappa: float,
    f: np.ndarray,
    r: np.ndarray,
    want: np.ndarray,
    d_i: np.ndarray,
    d_b: np.ndarray,
) -> float:
    """Fill ``r = f - clip(F(a + G f), 0, 1)``, the unclipped ``F`` and its derivatives
    (see ``tick_shares``); return ``r @ r``."""
    ticks = f.shape[0]
    norm = 0.0
    for t in range(ticks):
        current = a[0, t]
        primary = a[1, t]
        for s in range(ticks):
            current += g[0, t, s] * f[s]
            primary += g[1, t, s] * f[s]
        lo, hi = low[t], high[t]
        if primary < lo:
            rise = kappa * (hi - primary)
            share = -current / rise
            want[t], d_i[t], d_b[t] = share, -1.0 / rise, share / (hi - primary)
        elif primary > hi:
            fall = kappa * (primary - lo)
            want[t] = 1.0 - current / fall
            d_i[t], d_b[t] = -1.0 / fall, current / (fall * (primary - lo))
        else:
            span = hi - lo
            want[t] = (primary - lo - current / kappa) / span
            d_i[t], d_b[t] = -1.0 / (kappa * span), 1.0 / span
        r[t] = f[t] - min(max(want[t], 0.0), 1.0)
        norm += r[t] * r[t]
    return norm


@jit.njit(error_model="numpy")
def fixed_point(
    a: np.ndarray,
    g: np.ndarray,
    low: np.ndarray,
    high: np.ndarray,
    kappa: float,
    f0: np.ndarray,
    steps: int,
    tol: float,
    min_step: float,
) -> tuple[np.ndarray, bool]:
    """Shares ``f = clip(F(a + G f), 0, 1)`` by damped semismooth Newton from ``f0``.

    ``a``, ``g``, ``low``, ``high``, ``kappa`` and the result are those of
    :func:`usmdrive.power.steady_diodes._fixed_point_reference` (``f0`` its ``f``);
    ``steps``, ``tol`` and ``min_step`` are the Newton steps allowed, the largest
    residual (1) that counts as found and the smallest line-search step.
    """
    ticks = f0.shape[0]
    f = f0.copy()
    r, want, d_i, d_b = np.empty(ticks), np.empty(ticks), np.empty(ticks), np.empty(ticks)
    r_t, want_t, d_i_t, d_b_t = np.empty(ticks), np.empty(ticks), np.empty(ticks), np.empty(ticks)
    step = np.empty(ticks)
    trial = np.empty(ticks)
    norm = _residual(a, g, low, high, kappa, f, r, want, d_i, d_b)
    for _ in range(steps):
        if np.max(np.abs(r)) <= tol:
            return f, True
        free = np.flatnonzero((want > 0.0) & (want < 1.0))
        for t in range(ticks):
            step[t] = -r[t]
        n_free = free.shape[0]
        if n_free:
            is_free = np.zeros(ticks, np.bool_)
            is_free[free] = True
            jac = np.eye(n_free)
            rhs = np.empty(n_free)
            for i in range(n_free):
                t = free[i]
                total = -r[t]
                for s in range(ticks):
                    slope = d_i[t] * g[0, t, s] + d_b[t] * g[1, t, s]
                    if not is_free[s]:
                        total += slope * step[s]
                rhs[i] = total
                for j in range(n_free):
                    s = free[j]
                    jac[i, j] -= d_i[t] * g[0, t, s] + d_b[t] * g[1, t, s]
            solved = np.linalg.solve(jac, rhs)
            for i in range(n_free):
                step[free[i]] = solved[i]
        length = 1.0
        while True:
            for t in range(ticks):
                trial[t] = min(max(f[t] + length * step[t], 0.0), 1.0)
            n_trial = _residual(a, g, low, high, kappa, trial, r_t, want_t, d_i_t, d_b_t)
            if n_trial < norm or length < min_step:
                break
            length *= 0.5
        f[:] = trial
        r[:], want[:], d_i[:], d_b[:] = r_t, want_t, d_i_t, d_b_t
        norm = n_trial
    return f, np.max(np.abs(r)) <= tol


@jit.njit
def periodic_response(
    rho: np.ndarray,
    cumulative: np.ndarray,
    start: np.ndarray,
    length: np.ndarray,
    source_pos: np.ndarray,
    source_neg: np.ndarray,
    dead: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Periodic current and primary voltage at the dead ticks with every dead tick on its
    positive-current level, and their change per dead tick moved across.

    Parameters
    ----------
    rho, cumulative : ndarray of float, shape (2, N) and (2, N + 1)
        The periodic response ``d`` ticks after a 1 V tick, and its running sums.
    start, length : ndarray of float
        First count and length (counts) of each piece of a layout.
    source_pos, source_neg : ndarray of float
        Each piece's level with the current positive / negative, V.
    dead : ndarray of int
        The dead ticks' pieces.

    Returns
    -------
    (a_pos, g)
        Shapes (2, ticks) and (2, ticks, ticks), as ``SteadyDiodes._prepared`` gives.
    """
    n = rho.shape[1]
    ticks = dead.shape[0]
    is_dead = np.zeros(start.shape[0], np.bool_)
    tau = np.empty(ticks, np.int64)  # each dead tick's first count
    for t in range(ticks):
        is_dead[dead[t]] = True
        tau[t] = int(start[dead[t]])
    a_pos = np.zeros((2, ticks))
    g = np.empty((2, ticks, ticks))
    for r in range(2):
        for t in range(ticks):
            total = 0.0
            for p in range(start.shape[0]):
                if is_dead[p]:
                    continue
                # lags (tau - u - 1) mod N for u in the piece [s, s + l), consecutive
                hi = (tau[t] - int(start[p]) - 1) % n
                piece = cumulative[r, hi + 1] - cumulative[r, hi + 1 - int(length[p])]
                total += piece * source_pos[p]
            for s in range(ticks):
                response = rho[r, (tau[t] - tau[s] - 1) % n]
                low = source_pos[dead[s]]
                total += response * low
                g[r, t, s] = response * (source_neg[dead[s]] - low)
            a_pos[r, t] = total
    return a_pos, g


@jit.njit
def harmonic_diodes(
    weight: np.ndarray,
    source_pos: np.ndarray,
    source_neg: np.ndarray,
    dead: np.ndarray,
    turns: np.ndarray,
    ripple_admittance: np.ndarray,
    thevenin: complex,
    z_out: complex,
    motional: complex,
    per_volt: complex,
    series: complex,
    turns_ratio: float,
    passes: int,
    settled: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The harmonic rule's dead-tick diodes, by fixed-point passes on the bridge current.

    Each pass: the levels with each dead tick's diodes by the sign of the harmonic current
    there, their harmonics, the piezo voltage ``H V_1 - Z_out (I_m + Y V_1)`` and the
    bridge current
    ``(V_1 - V_piezo / n) / Z_series``, the harmonics' currents ``V_k Y_k``; until the
    fundamental current moves by less than ``settled`` of itself.

    Parameters
    ----------
    weight : ndarray of complex, shape (pieces, orders)
        The layout's Fourier weights.
    source_pos, source_neg : ndarray of float
        Each piece's level with the current positive / negative, V.
    dead : ndarray of int
        The dead ticks' pieces.
    turns : ndarray of complex, shape (ticks, orders)
        ``e^{j k θ}`` at each dead tick's start.
    ripple_admittance : ndarray of complex, shape (orders - 1,)
        ``1 / Z_in(k ω)`` for orders 2 and up, S.
    thevenin, z_out : complex
        The network's Thevenin gain ``H`` (1) and output impedance (ohm).
    motional, per_volt : complex
        The motional current ``I_m`` (A) and what it adds per volt of fundamental (A/V).
    series : complex
        Primary series impedance, ohm.
    turns_ratio : float
        Transformer ratio, 1.
    passes : int
        Passes allowed.
    settled : float
        Relative change of the current that stops the passes.

    Returns
    -------
    (decided, current)
        The harmonic current at each dead tick's start (A) whose signs gave the last
        pass's diodes, and the current the last pass's levels draw there (A).
    """
    pieces, orders = weight.shape
    ticks = dead.shape[0]
    levels = source_pos.copy()
    harmonics = np.zeros(orders, np.complex128)  # fundamental current, then ripple
    current_at = np.zeros(ticks)
    decided = np.zeros(ticks)
    for _ in range(passes):
        for t in range(ticks):
            total = 0.0
            for k in range(orders):
                total += (turns[t, k] * harmonics[k]).real
            decided[t] = total
            p = dead[t]
            levels[p] = source_neg[p] if total < 0.0 else source_pos[p]
        voltage = np.zeros(orders, np.complex128)
        for p in range(pieces):
            for k in range(orders):
                voltage[k] += levels[p] * weight[p, k]
        previous = harmonics[0]
        v_piezo = thevenin * voltage[0] - z_out * (motional + per_volt * voltage[0])
        current = (voltage[0] - v_piezo / turns_ratio) / series
        harmonics[0] = current
        for k in range(1, orders):
            harmonics[k] = voltage[k] * ripple_admittance[k - 1]
        if abs(current - previous) <= settled * abs(current):
            break
    for t in range(ticks):
        total = 0.0
        for k in range(orders):
            total += (turns[t, k] * harmonics[k]).real
        current_at[t] = total
    return decided, current_at


@jit.njit
def layout_pieces(
    seg_start: np.ndarray,
    seg_length: np.ndarray,
    seg_dead: np.ndarray,
    levels: np.ndarray,
    spin: np.ndarray,
    orders: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A bridge layout's pieces: whole segments where no leg is dead, single ticks where
    one is, and their Fourier weights.

    Parameters
    ----------
    seg_start, seg_length : ndarray of int
        Each segment's first count and length, counts (they tile the period).
    seg_dead : ndarray of bool
        The segments whose topology follows the current sign.
    levels : ndarray of float, shape (segments, 4)
        Each segment's level with the current positive / negative (V) and its bus sign
        with the current positive / negative.
    spin : ndarray of complex, shape (N + 1, orders)
        ``e^{-j k 2π s / N}`` for every count s of the period.
    orders : ndarray of int
        Harmonic orders k.

    Returns
    -------
    (weight, levels, dead_pieces, length, start)
        Fourier weights (pieces, orders); the four levels of each piece (pieces, 4);
        the pieces that are dead ticks; each piece's length and first count (float),
        as :class:`usmdrive.power.bridge.BridgeLayout` holds them.
    """
    segments = seg_start.shape[0]
    count = 0
    dead_count = 0
    for i in range(segments):
        if seg_dead[i]:
            count += seg_length[i]
            dead_count += seg_length[i]
        else:
            count += 1
    start = np.empty(count, np.int64)
    length = np.empty(count)
    table = np.empty((count, 4))
    dead = np.empty(dead_count, np.int64)
    p = 0
    d = 0
    for i in range(segments):
        ticks = seg_length[i] if seg_dead[i] else 1
        for j in range(ticks):
            start[p] = seg_start[i] + j
            length[p] = 1.0 if seg_dead[i] else seg_length[i]
            table[p, :] = levels[i, :]
            if seg_dead[i]:
                dead[d] = p
                d += 1
            p += 1
    period = spin.shape[0] - 1
    n_orders = orders.shape[0]
    weight = np.empty((count, n_orders), np.complex128)
    for k in range(n_orders):
        # dividing by j π k the way numpy does (Smith's rule with a zero real part), so
        # the weights are the reference's to the last bit
        scale = 1.0 / (np.pi * orders[k])
        for p in range(count):
            # the pieces tile the period, so each one ends where the next begins
            end = start[p + 1] if p + 1 < count else period
            change = spin[start[p], k] - spin[end, k]
            weight[p, k] = complex(change.imag * scale, -change.real * scale)
    return weight, table, dead, length, start.astype(np.float64)


#: leg states in :func:`bridge_pieces` (``usmdrive.power.pwm.LegState``)
_HIGH, _LOW, _DEAD = 0, 1, 2


@jit.njit
def _leg_state(rise: int, count: int, period: int, dead: int) -> int:
    """A leg's gate state at ``count`` (``usmdrive.power.pwm.leg_state``): high over
    ``[rise + d, rise + N/2)``, low over ``[rise + N/2 + d, rise + N)``, dead between."""
    fall = (rise + period // 2) % period
    start = (rise + dead) % period
    if (count - start) % period < (fall - start) % period:
        return _HIGH
    start = (fall + dead) % period
    if (count - start) % period < (rise - start) % period:
        return _LOW
    return _DEAD


@jit.njit
def _leg_level(state: int, current_out: bool, bus_v: float, diode_v: float) -> tuple[float, int]:
    """A leg's level (V) and bus connection (``usmdrive.power.bridge._leg``)."""
    if state == _HIGH:
        return bus_v, 1
    if state == _LOW:
        return 0.0, 0
    if current_out:  # the low-side diode carries the current out of the node
        return -diode_v, 0
    return bus_v + diode_v, 1  # the high-side diode returns it to the bus


@jit.njit
def bridge_pieces(
    enabled: bool,
    rise_a: int,
    rise_b: int,
    period: int,
    dead: int,
    bus_v: float,
    diode_v: float,
    spin: np.ndarray,
    orders: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A bridge layout's pieces from its registers: the segments of constant gate state
    (``usmdrive.power.pwm.bridge_segments``), their levels either way the current flows
    (``usmdrive.power.bridge.topology``), then :func:`layout_pieces`.

    Parameters
    ----------
    enabled : bool
        The channel switches (else both low sides stay on).
    rise_a, rise_b : int
        Counts at which legs a and b turn high.
    period, dead : int
        Period and dead time, counts.
    bus_v, diode_v : float
        Bus voltage and body-diode drop, V.
    spin, orders
        As for :func:`layout_pieces`, which gives the result.
    """
    if not enabled:
        return layout_pieces(np.zeros(1, np.int64), np.full(1, period, np.int64),
                             np.zeros(1, np.bool_), np.zeros((1, 4)), spin, orders)
    half = period // 2
    cuts = np.empty(9, np.int64)
    cuts[0] = 0
    for i, rise in enumerate((rise_a, rise_b)):
        for j, offset in enumerate((0, dead, half, half + dead)):
            cuts[1 + 4 * i + j] = (rise + offset) % period
    cuts = np.unique(cuts)
    segments = cuts.shape[0]
    seg_length = np.empty(segments, np.int64)
    seg_dead = np.empty(segments, np.bool_)
    levels = np.empty((segments, 4))
    for i in range(segments):
        stop = cuts[i + 1] if i + 1 < segments else period
        seg_length[i] = stop - cuts[i]
        leg_a = _leg_state(rise_a, cuts[i], period, dead)
        leg_b = _leg_state(rise_b, cuts[i], period, dead)
        seg_dead[i] = leg_a == _DEAD or leg_b == _DEAD
        # current out of leg a positive (columns 0, 2), then negative (1, 3)
        for column, positive in ((0, True), (1, False)):
            level_a, bus_a = _leg_level(leg_a, positive, bus_v, diode_v)
            level_b, bus_b = _leg_level(leg_b, not positive, bus_v, diode_v)
            levels[i, column] = level_a - level_b
            levels[i, column + 2] = bus_a - bus_b
    return layout_pieces(cuts, seg_length, seg_dead, levels, spin, orders)


@jit.njit
def shares_problem(
    a_pos: np.ndarray,
    g_pos: np.ndarray,
    turn: np.ndarray,
    primary: np.ndarray,
    motional: complex,
    per_volt: complex,
    source_pos: np.ndarray,
    source_neg: np.ndarray,
    dead: np.ndarray,
    fundamental: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """The shares' fixed-point problem ``(a, G)`` of ``SteadyDiodes.problem``.

    ``a = a_pos + Re(P I_m e^{jθ})`` with the motional current
    ``I_m = motional + per_volt V_1`` at every share 0, and ``G = G_pos +
    Re(P per_volt e^{jθ}) ΔV_1``: the motional current follows the fundamental, which
    is linear in the shares (``ΔV_1`` per unit share of each dead tick).

    Parameters
    ----------
    a_pos, g_pos : ndarray of float, shapes (2, ticks) and (2, ticks, ticks)
        ``SteadyDiodes._prepared``'s responses to the levels (A, V) and per share.
    turn : ndarray of complex, shape (ticks,)
        ``e^{jθ}`` at each dead tick's start.
    primary : ndarray of complex, shape (2,)
        Primary current (A) and voltage (V) phasors per ampere of motional current.
    motional, per_volt : complex
        The motional current (A) and what it adds per volt of fundamental (A/V).
    source_pos, source_neg : ndarray of float
        Each piece's level with the current positive / negative, V.
    dead : ndarray of int
        The dead ticks' pieces.
    fundamental : ndarray of complex
        Each piece's Fourier weight of order 1.
    """
    pieces = source_pos.shape[0]
    ticks = dead.shape[0]
    base = 0j  # the fundamental with every share 0, V
    for p in range(pieces):
        base += source_pos[p] * fundamental[p]
    current = motional + per_volt * base
    step = np.empty(ticks, np.complex128)
    for s in range(ticks):
        p = dead[s]
        step[s] = (source_neg[p] - source_pos[p]) * fundamental[p]
    a = np.empty((2, ticks))
    g = np.empty((2, ticks, ticks))
    for r in range(2):
        for t in range(ticks):
            a[r, t] = a_pos[r, t] + (primary[r] * current * turn[t]).real
            linear = primary[r] * per_volt * turn[t]
            for s in range(ticks):
                g[r, t, s] = g_pos[r, t, s] + (linear * step[s]).real
    return a, g


@jit.njit
def clear_of_zero(
    levels: np.ndarray,
    length: np.ndarray,
    dead: np.ndarray,
    source_pos: np.ndarray,
    source_neg: np.ndarray,
    current: np.ndarray,
    per_variation: float,
    loop_resistance: float,
    kappa: float,
    primary_v: float,
) -> bool:
    """``EnvelopeChain._clear_of_zero``: the harmonic current at every dead tick clears
    the bound on what the left-out orders and the mean add, and a tick's change.

    Parameters
    ----------
    levels, length : ndarray of float
        Each piece's level (V) and length (ticks).
    dead : ndarray of int
        The dead ticks' pieces.
    source_pos, source_neg : ndarray of float
        Each piece's level with the current positive / negative, V.
    current : ndarray of float
        The harmonic current at each dead tick's start, A.
    per_variation : float
        The left-out orders' current per volt of the waveform's total variation, A/V.
    loop_resistance : float
        What the mean drives its current through, ohm.
    kappa : float
        A tick over the loop inductance, A/V.
    primary_v : float
        A bound on the primary voltage, V.
    """
    pieces = levels.shape[0]
    variation = abs(levels[0] - levels[pieces - 1])
    area = 0.0
    period = 0.0
    for p in range(pieces):
        if p + 1 < pieces:
            variation += abs(levels[p + 1] - levels[p])
        area += levels[p] * length[p]
        period += length[p]
    level = 0.0
    least = np.inf
    for t in range(dead.shape[0]):
        level = max(level, abs(source_neg[dead[t]]), abs(source_pos[dead[t]]))
        least = min(least, abs(current[t]))
    tail = per_variation * variation + abs(area) / period / loop_resistance
    return least > tail + kappa * (level + primary_v)


def _warm_up() -> None:
    """Run each kernel once on a two-tick problem (compiles, or loads numba's cache)."""
    a = np.array([[0.1, -0.1], [1.0, -1.0]])
    g = np.full((2, 2, 2), 0.01)
    low, high = np.array([-0.7, -0.7]), np.array([12.7, 12.7])
    fixed_point(a, g, low, high, 1e-3, np.zeros(2), 4, 1e-9, 1e-3)
    weight = np.ones((4, 3), np.complex128)
    levels = np.array([12.0, 0.0, -0.7, 0.0])
    shares_problem(a, g, np.ones(2, np.complex128), np.ones(2, np.complex128), 0.1j, 0.01 + 0j,
                   levels, levels, np.array([0, 2]), weight[:, 0])
    rho = np.ones((2, 8))
    cumulative = np.cumsum(np.ones((2, 9)), axis=1)
    tau = np.array([2, 5])
    starts, lengths = np.array([0.0, 2.0, 3.0, 5.0]), np.array([2.0, 1.0, 2.0, 1.0])
    periodic_response(rho, cumulative, starts, lengths, levels, levels, np.array([1, 3]))
    spin = np.exp(-1j * np.outer(np.arange(9.0), np.arange(1, 4)))
    spin.flags.writeable = False  # as the bridge's cached tables are
    bridge_pieces(True, 1, 3, 8, 1, 12.0, 0.7, spin, np.arange(1, 4))
    bridge_pieces(False, 1, 3, 8, 1, 12.0, 0.7, spin, np.arange(1, 4))
    clear_of_zero(levels, np.ones(4), tau - 2, levels, levels, low, 1e-3, 0.5, 1e-3, 10.0)
    harmonic_diodes(weight, levels, levels, tau - 2, np.ones((2, 3), np.complex128),
                    np.ones(2, np.complex128), 1j, 1.0 + 0j, 0j, 0j, 1.0 + 1j, 10.0, 2, 1e-9)


jit.register_warmup(__name__, _warm_up)
