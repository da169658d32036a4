"""The four channels' period maps stacked, applied period after period.

:class:`PeriodStack` keeps the installed period map of every channel in the arrays the
block kernel (:func:`usmdrive.power.switch_kernel.advance_mapped`) reads, and runs
either that kernel or :func:`advance_mapped_reference`, its plain numpy reference
(``USMDRIVE_JIT=0``): the periods of a block as batched matrix products over cached
powers of the maps, the diodes checked at every period start.
"""

from __future__ import annotations

import math
from typing import Protocol

import numpy as np

from usmdrive import jit
from usmdrive.power.switch_kernel import (
    ANCHOR_G,
    CURVATURE_MARGIN,
    N_LIVE,
    N_MAP_ROWS,
    QBUS,
    QDIODE,
    advance_mapped,
)

N_AUG = 9
ONE = 5
#: a padding row of a channel with no dead segment: the constant 1 times this, A
_NEVER_BINDING = 1e300
#: relative allowance for the rounding of a row norm
_NORM_SLACK = 1e-9


class MapRows(Protocol):
    """What the stack reads of a period map (see ``switch_exact.PeriodMap``)."""

    phi: np.ndarray
    phasor_rows: np.ndarray
    check_rows: np.ndarray
    curve_rows: np.ndarray


def maps_hold(check: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Per leading index, whether a period map's diodes hold (rows on the last axis)."""
    return check.min(axis=-1) > CURVATURE_MARGIN * np.abs(curve).max(axis=-1)


def advance_mapped_reference(
    powers: np.ndarray,
    phasor_cols: np.ndarray,
    check_cols: np.ndarray,
    x: np.ndarray,
    k_len: int,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Up to ``k_len`` periods of every channel by its map, as batched matrix products.

    Parameters
    ----------
    powers : ndarray (c, b + 1, 9, 9)
        Powers 0..b of each channel's period map (b >= k_len).
    phasor_cols : ndarray (c, 9, 6)
        Phasor rows of v_c, i_L, i_1 transposed, real and imaginary parts interleaved.
    check_cols : ndarray (c, 9, 2 r)
        Check rows then curvature rows, transposed (padded with rows that never bind).
    x : ndarray (c, 9)
        Augmented states at the first period's start.
    k_len : int
        Periods wanted.

    Returns
    -------
    (starts, phasors, taken)
        States at the starts of periods 0..k_len (c, k_len + 1, 9), the phasors of the
        periods taken (taken, c, 3), and how many were taken: up to the first period
        whose diodes might not hold in some channel.
    """
    n_ch = x.shape[0]
    if k_len + 1 == powers.shape[1]:
        # the whole table: one (b + 1) 9 x 9 product per channel
        flat = powers.reshape(n_ch, -1, N_AUG)
        starts = np.matmul(flat, x[:, :, None]).reshape(n_ch, k_len + 1, N_AUG)
    else:
        starts = np.matmul(powers[:, : k_len + 1], x[:, None, :, None])[..., 0]
    block = starts[:, :k_len]
    taken = k_len
    half = check_cols.shape[2] // 2
    if half:
        rows = np.matmul(block, check_cols)
        holds = maps_hold(rows[..., :half], rows[..., half:]).all(axis=0)
        bad = np.flatnonzero(~holds)
        if bad.size:
            taken = int(bad[0])
    phasors = np.matmul(block[:, :taken], phasor_cols).view(complex)  # (c, taken, 3)
    return starts, phasors.transpose(1, 0, 2), taken


class PeriodStack:
    """Every channel's installed period map, stacked for the block kernel.

    Parameters
    ----------
    n_channels : int
        Channels.
    block_periods : int
        Largest number of periods :meth:`advance` takes at once on the reference path
        (the powers of the maps it caches); the kernel has no such limit.
    """

    def __init__(self, n_channels: int, block_periods: int) -> None:
        self.n_channels = n_channels
        self.block_periods = block_periods
        self._maps: list[MapRows | None] = [None] * n_channels
        self.stacked = np.zeros((n_channels, N_AUG, N_MAP_ROWS))
        self.stacked[:, :, :N_AUG] = np.eye(N_AUG)
        self.checks = np.zeros((n_channels, 0, N_AUG))
        self.n_rows = np.zeros(n_channels, np.int64)
        self.bounds = np.zeros((n_channels, 4))
        self.anchor = np.zeros((n_channels, N_AUG + 2))
        self.anchor[:, ANCHOR_G] = -math.inf
        # the reference path's tables, built when it first needs them
        self._powers = np.zeros((n_channels, block_periods + 1, N_AUG, N_AUG))
        self._powers_built = [False] * n_channels
        self._phasor_cols = np.zeros((n_channels, N_AUG, 6))
        self._check_cols = np.zeros((n_channels, N_AUG, 0))

    def install(self, c: int, pmap: MapRows | None) -> None:
        """Make ``pmap`` channel ``c``'s map (None: the identity, for a walked channel)."""
        self._maps[c] = pmap
        phi = pmap.phi if pmap is not None else np.eye(N_AUG)
        rows = pmap.phasor_rows if pmap is not None else np.zeros((3, N_AUG), complex)
        self.stacked[c] = np.concatenate([phi, rows.real, rows.imag]).T
        self._phasor_cols[c] = np.stack([rows.real, rows.imag], axis=1).reshape(6, N_AUG).T
        self.anchor[c, ANCHOR_G] = -math.inf
        self._powers[c, 0] = np.eye(N_AUG)
        self._powers[c, 1] = phi
        self._powers_built[c] = False
        self._stack_checks()

    def _stack_checks(self) -> None:
        """The check and curvature rows of every channel, padded to the longest."""
        counts = [len(m.check_rows) if m is not None else 0 for m in self._maps]
        width = max(counts, default=0)
        checks = np.zeros((self.n_channels, 2 * width, N_AUG))
        for c, m in enumerate(self._maps):
            n = counts[c]
            if n:
                checks[c, :n] = m.check_rows  # type: ignore[union-attr]
                checks[c, width : width + n] = m.curve_rows  # type: ignore[union-attr]
                # padding repeats a row: the smallest and the largest stay the same
                checks[c, n:width] = m.check_rows[0]  # type: ignore[union-attr]
                checks[c, width + n :] = m.curve_rows[0]  # type: ignore[union-attr]
                self.bounds[c] = np.concatenate(
                    [_row_bounds(m.check_rows), _row_bounds(m.curve_rows)]  # type: ignore[union-attr]
                )
            else:
                checks[c, :width, ONE] = _NEVER_BINDING
                self.bounds[c] = 0.0
        self.checks = checks
        self.n_rows = np.array(counts, np.int64)
        self._check_cols = checks.transpose(0, 2, 1).copy()

    def _build_powers(self) -> None:
        for c in range(self.n_channels):
            if not self._powers_built[c]:
                pw = self._powers[c]
                for k in range(2, self.block_periods + 1):
                    pw[k] = pw[1] @ pw[k - 1]
                self._powers_built[c] = True

    def advance(
        self,
        x: np.ndarray,
        k_len: int,
        period_s: float,
        phasors: np.ndarray,
        bus: np.ndarray,
        offset: int,
    ) -> int:
        """Up to ``k_len`` periods of ``period_s`` seconds by the maps from ``x`` (in place).

        Writes the periods' phasors (V, A) and mean bus currents (A) to
        ``phasors[offset:]`` and ``bus[offset:]``; returns how many periods were taken
        (fewer where a period's diodes might not hold: it is to be walked).
        """
        if jit.enabled():
            return int(
                advance_mapped(
                    self.stacked, self.checks, self.n_rows, self.bounds, self.anchor,
                    x, k_len, offset, period_s, phasors, bus,
                )
            )
        k_len = min(k_len, self.block_periods)
        if k_len > 1:
            self._build_powers()
        starts, block_phasors, taken = advance_mapped_reference(
            self._powers, self._phasor_cols, self._check_cols, x, k_len
        )
        phasors[offset : offset + taken] = block_phasors
        dq = starts[:, 1 : taken + 1, QBUS] - starts[:, :taken, QBUS]
        bus[offset : offset + taken] = dq.T / period_s
        x[:] = starts[:, taken]
        return taken


def _row_bounds(rows: np.ndarray) -> np.ndarray:
    """(largest 1-norm over the live columns, largest accumulator sum) of some rows."""
    live = float(np.abs(rows[:, :N_LIVE]).sum(axis=1).max())
    acc = float((np.abs(rows[:, QBUS]) + np.abs(rows[:, QDIODE])).max())
    # a norm rounded low would make the bound claim too much
    return np.array([live, acc]) * (1.0 + _NORM_SLACK)
