"""Dead-time diodes decided from the network's real state, walking one period.

While a leg is dead its body diodes follow the sign of the primary current. The
switch-exact chain decides that tick by tick from its state. :meth:`EnvelopeChain.solve`
has no state (it looks for the periodic solution) and decides from the periodic current
(:mod:`usmdrive.power.steady_diodes`); :meth:`EnvelopeChain.step` does have one: the
real state at the step's start,
``x = Re(Z e^{jθ}) + r(θ)`` (amplitudes plus the waveform's residual, see
:mod:`usmdrive.power.residual`). :class:`DiodeWalk` carries that state through the
period in closed form between the dead segments (modal coordinates, the motional current
a sinusoid), and through each dead segment tick by tick with the switch-exact chain's
rule: the diodes commutate where the current crosses zero within the tick, and where the
primary voltage lies between the two diode levels the current stays at zero and the
node follows the primary (:func:`~usmdrive.power.steady_diodes.tick_shares` gives a
tick's share of each diode's level).

So a transient (a soft start, a step of the width) sets the diodes by the current the
circuit has then, not by the periodic current a steady state would have; a period
decided from a periodic current after a width step put the diodes of whole dead segments
on the wrong side, and the network rang with it for milliseconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from usmdrive.power.bridge import BridgeLayout
from usmdrive.power.modal import ROW_IL, ROW_VC, ModalNetwork

#: walks kept per channel (a soft start visits a few hundred register sets)
WALK_CACHE = 512


@dataclass(frozen=True)
class _Stretch:
    """Consecutive pieces of the period walked as one step of the modal state.

    Attributes
    ----------
    decay : ndarray of complex (3,)
        ``e^{λ τ}`` over the stretch.
    drive : ndarray of complex (3,) or (ticks, 3)
        Fixed stretch: the modal state its levels add. Dead stretch: the modal state each
        tick's level adds per volt.
    motional_pos, motional_neg : ndarray of complex (3,)
        Modal state added per ampere of the motional phasor ``I`` and of ``conj(I)``.
    pieces : ndarray of int
        Dead stretch: the layout pieces (single ticks) in time order; empty when fixed.
    turn : complex
        ``e^{jθ}`` at the stretch's start.
    """

    decay: np.ndarray
    drive: np.ndarray
    motional_pos: np.ndarray
    motional_neg: np.ndarray
    pieces: np.ndarray
    turn: complex


class DiodeWalk:
    """Diode decisions of one channel's bridge from its network's state.

    Parameters
    ----------
    modal : ModalNetwork
        The channel's envelope network in its eigenbasis.
    """

    def __init__(self, modal: ModalNetwork) -> None:
        self.modal = modal
        # keyed by the layout's id, which stays unique while the entry holds the layout
        self._walks: dict[tuple[int, float, int], tuple[BridgeLayout, list[_Stretch]]] = {}

    def decide(
        self, layout: BridgeLayout, state: np.ndarray, motional: complex, omega: float, theta: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Levels and bus signs of every piece for a period entered in ``state``.

        Parameters
        ----------
        layout : BridgeLayout
            The bridge's pieces for its registers and bus voltage.
        state : ndarray of float (3,)
            Real ``(i_L, i_m, v_c)`` at the walk's start, A, A, V.
        motional : complex
            Motional current phasor, held over the period, A.
        omega : float
            Angular frequency, rad/s.
        theta : float
            Drive phase at the start, rad (the walk starts at the nearest clock tick).

        Returns
        -------
        (levels, bus)
            Bridge level (V) and bus connection sign of each piece of ``layout``.
        """
        m = self.modal
        levels = layout.source_pos.copy()
        bus = layout.bus_pos.copy()
        if not len(layout.dead_pieces):
            return levels, bus
        kappa = m.amps_per_volt_tick
        damping = m.loop_resistance * kappa
        # the primary's voltage moves by volts per tick over a dead segment (300 Vpp at
        # 47.5 kHz: 1 V in 10 ticks, 0.7 mA through the inductance): taken linear there
        slope_vc = m.a[ROW_VC] * m.tick_s / m.turns_ratio
        slope_i1 = m.b_1[ROW_VC] * m.tick_s / m.turns_ratio
        conj_i = motional.conjugate()
        xi = m.to_modes(state).astype(complex)
        for stretch in self._stretches(layout, omega, theta):
            pieces = stretch.pieces
            if len(pieces):
                x = m.to_state(xi)
                current = float(x[ROW_IL])
                back = float(x[ROW_VC]) / m.turns_ratio  # the primary's voltage
                i_1 = (motional * stretch.turn).real
                slope = float(slope_vc @ x + slope_i1 * i_1)
                pos = layout.source_pos[pieces]
                neg = layout.source_neg[pieces]
                held = np.empty(len(pieces))
                shares = np.empty(len(pieces))
                for t in range(len(pieces)):
                    primary = back + slope * (t + 0.5)  # the back voltage at the tick's middle
                    low, high = float(pos[t]), float(neg[t])
                    f = _tick_share(current, primary, low, high, kappa)
                    level = low + f * (high - low)
                    held[t], shares[t] = level, f
                    if low < primary < high and 0.0 < f < 1.0:
                        current = 0.0  # it reached zero inside the band and stays there
                    else:
                        current += kappa * (level - primary) - damping * current
                run = held
                levels[pieces] = run
                bus[pieces] = layout.bus_pos[pieces] + shares * (
                    layout.bus_neg[pieces] - layout.bus_pos[pieces]
                )
                xi = stretch.decay * xi + run @ stretch.drive
            else:
                xi = stretch.decay * xi + stretch.drive
            xi = xi + motional * stretch.motional_pos + conj_i * stretch.motional_neg
        return levels, bus

    def _stretches(self, layout: BridgeLayout, omega: float, theta: float) -> list[_Stretch]:
        """The period from the tick nearest ``theta`` on, as fixed and dead stretches."""
        ticks = round(float(layout.length.sum()))
        first = round((theta % (2.0 * math.pi)) / (2.0 * math.pi) * ticks) % ticks
        key = (id(layout), omega, first)
        hit = self._walks.get(key)
        if hit is not None:
            return hit[1]
        # the pieces in time order from `first`, the one it falls inside cut in two
        atoms: list[tuple[int, int, int]] = []  # (start tick, length, piece)
        starts = layout.start.astype(int)
        lengths = layout.length.astype(int)
        inside = int(np.searchsorted(starts, first, side="right")) - 1
        order = [*range(inside, len(starts)), *range(0, inside + 1)]
        for j, p in enumerate(order):
            s, n = int(starts[p]), int(lengths[p])
            if j == 0:
                atoms.append((first, s + n - first, p))
            elif j == len(order) - 1:
                if first > s:
                    atoms.append((s, first - s, p))
            else:
                atoms.append((s, n, p))
        dead = np.zeros(len(starts), bool)
        dead[layout.dead_pieces] = True
        stretches: list[_Stretch] = []
        k = 0
        while k < len(atoms):
            j = k
            while j < len(atoms) and dead[atoms[j][2]] == dead[atoms[k][2]]:
                j += 1
            stretches.append(
                self._stretch(layout, atoms[k:j], bool(dead[atoms[k][2]]), omega, ticks)
            )
            k = j
        if len(self._walks) >= WALK_CACHE:
            self._walks.clear()
        self._walks[key] = (layout, stretches)
        return stretches

    def _stretch(
        self,
        layout: BridgeLayout,
        atoms: list[tuple[int, int, int]],
        dead: bool,
        omega: float,
        ticks: int,
    ) -> _Stretch:
        """One stretch's maps: atoms ``(start tick, length, piece)`` in time order."""
        m = self.modal
        lam = m.lam
        begin = atoms[0][0]
        # atoms may wrap past the period end: time in ticks from the stretch's start
        offsets = np.array([(s - begin) % ticks for s, _, _ in atoms], float)
        lengths = np.array([n for _, n, _ in atoms], float)
        total = float(offsets[-1] + lengths[-1])
        ends = offsets + lengths
        # modal state at the stretch's end per volt held over each atom
        per_volt = (
            np.exp(np.outer(total - ends, lam)) * np.expm1(np.outer(lengths, lam)) / lam
        ) * m.beta_u
        pieces = np.array([p for _, _, p in atoms], int)
        drive = per_volt if dead else layout.source_pos[pieces] @ per_volt
        w_tick = omega * m.tick_s
        turn = complex(
            math.cos(2.0 * math.pi * begin / ticks), math.sin(2.0 * math.pi * begin / ticks)
        )
        decay = np.exp(lam * total)
        up = 0.5 * m.beta_1 * turn * (np.exp(1j * w_tick * total) - decay) / (1j * w_tick - lam)
        down = (
            0.5
            * m.beta_1
            * turn.conjugate()
            * (np.exp(-1j * w_tick * total) - decay)
            / (-1j * w_tick - lam)
        )
        return _Stretch(decay, drive, up, down, pieces if dead else np.zeros(0, int), turn)


def _tick_share(current: float, primary: float, low: float, high: float, kappa: float) -> float:
    """:func:`~usmdrive.power.steady_diodes.tick_shares` of one tick, clipped to 0..1
    (scalar: the walk goes tick by tick)."""
    if primary < low:
        share = -current / (kappa * (high - primary))
    elif primary > high:
        share = 1.0 - current / (kappa * (primary - low))
    else:
        share = (primary - low - current / kappa) / (high - low)
    return min(1.0, max(0.0, share))
