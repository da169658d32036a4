"""The network's response to the bridge waveform beyond its fundamental.

The envelope carries each network as rotating-frame amplitudes ``Z`` driven by the
bridge output's fundamental. The real state is ``x(t) = Re(Z e^{jθ}) + r(θ)``, where
``r`` is the periodic steady response of the network to the rest of the waveform (its
harmonics and any mean): the triangular ripple of the primary current (about 0.1 A) and
up to a few volts of harmonics on the piezo. ``r`` has no fundamental, so it adds
nothing to a period's demodulated phasor while the waveform stays the same. When the
waveform changes (a new pulse width, other dead-time diodes, the bus switched), the real
state is continuous but ``r`` jumps; the difference goes into ``Z``, where the network
rings it out at its own resonance, close to the drive frequency. Dropping it is the
envelope's slowly-varying assumption: through a soft start, where the width moves every
few periods, it put the piezo phasor 0.4 % of full scale and up to 2° off the
switch-exact chain's.

:class:`WaveformResidual` evaluates ``r(θ)`` exactly for the piecewise-constant bridge
levels of a :class:`~usmdrive.power.bridge.BridgeLayout`, in the network's eigenbasis
(no truncated harmonic series: the ripple's corners converge slowly).
"""

from __future__ import annotations

import math

import numpy as np

from usmdrive.power.bridge import BridgeLayout
from usmdrive.power.modal import ModalNetwork

#: periodic solutions kept per channel (a soft start visits a few hundred waveforms)
RESIDUAL_CACHE = 512


class WaveformResidual:
    """Periodic response of one channel's network to a bridge waveform less its fundamental.

    The motional current is an input of the envelope's network (a phasor from the plant),
    so it has no part here.

    Parameters
    ----------
    modal : ModalNetwork
        The channel's envelope network in its eigenbasis.
    """

    def __init__(self, modal: ModalNetwork) -> None:
        self.modal = modal
        self._fundamental: dict[float, np.ndarray] = {}
        # keyed by the layout's id, which stays unique while the entry holds the layout
        self._start_modes: dict[tuple[int, bytes], tuple[BridgeLayout, np.ndarray]] = {}

    def at(self, layout: BridgeLayout, levels: np.ndarray, omega: float,
           theta: float) -> np.ndarray:
        """``r(θ)``: the periodic state less its fundamental's part, at drive phase θ.

        Parameters
        ----------
        layout : BridgeLayout
            Pieces of the period (clock ticks).
        levels : ndarray of float
            Bridge level over each piece, V.
        omega : float
            Angular frequency of the period, rad/s.
        theta : float
            Drive phase within the period, rad.

        Returns
        -------
        ndarray of float, shape (3,)
            ``(i_L, i_m, v_c)`` of the residual, A, A, V.
        """
        m = self.modal
        ticks = float(layout.length.sum())
        t0 = (theta % (2.0 * math.pi)) / (2.0 * math.pi) * ticks
        xi = self._modes_at_start(layout, levels, ticks)
        if t0 > 0.0:
            # carry the periodic solution from the period start to t0, through the pieces
            # (or the parts of them) that lie before it
            a = np.minimum(layout.start, t0)
            b = np.minimum(layout.start + layout.length, t0)
            lam = m.lam
            inner = (np.exp(np.outer(t0 - a, lam)) - np.exp(np.outer(t0 - b, lam))) / lam
            xi = np.exp(lam * t0) * xi + m.beta_u * (levels @ inner)
        phasor = levels @ layout.weight[:, 0]
        first = self._fundamental_response(omega) * phasor * complex(math.cos(theta),
                                                                     math.sin(theta))
        return m.to_state(xi) - first.real

    def _modes_at_start(self, layout: BridgeLayout, levels: np.ndarray,
                        ticks: float) -> np.ndarray:
        """Modal amplitudes of the periodic solution at the period start."""
        key = (id(layout), levels.tobytes())
        hit = self._start_modes.get(key)
        if hit is not None:
            return hit[1]
        lam = self.modal.lam
        end = layout.start + layout.length
        weights = np.exp(np.outer(ticks - end, lam)) * \
            np.expm1(np.outer(layout.length, lam)) / lam
        xi = self.modal.beta_u * (levels @ weights) / -np.expm1(lam * ticks)
        if len(self._start_modes) >= RESIDUAL_CACHE:
            self._start_modes.clear()
        self._start_modes[key] = (layout, xi)
        return xi

    def _fundamental_response(self, omega: float) -> np.ndarray:
        """The states' phasors per volt of bridge fundamental at ``omega`` (cached)."""
        hit = self._fundamental.get(omega)
        if hit is None:
            hit = self.modal.fundamental_response(omega)
            self._fundamental[omega] = hit
        return hit
