"""The envelope's network of one channel in its eigenbasis, time in PWM clock ticks.

The envelope carries three states per channel, ``x = (i_L, i_m, v_c)`` (primary current,
magnetising current, piezo voltage), driven by the bridge voltage ``u`` and drawn on by
the motional current ``i_1`` (an input: the plant's, or the switch-exact chain's)::

    x' = A x + b_u u + b_1 i_1

The state matrix has one real eigenvalue (the magnetising inductance's slow decay, tens of
ms) and the complex pair of the series inductance against the clamped capacitance. In the
modal coordinates ``ξ = V^{-1} x`` each mode evolves on its own, so a constant level over
a stretch of time, or a sinusoidal motional current, integrates in closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usmdrive.power.network import IL, IM, VC, MatchingNetwork

#: the network states the envelope carries: primary current, magnetising current, piezo
ENVELOPE_STATES = (IL, IM, VC)
#: rows of the carried states in ``x``
ROW_IL, ROW_VC = 0, 2


@dataclass(frozen=True)
class ModalNetwork:
    """Eigen decomposition of one channel's envelope network.

    Attributes
    ----------
    a : ndarray (3, 3)
        State matrix, 1/s.
    b_u, b_1 : ndarray (3,)
        Input columns of the bridge voltage (A/(V s), V/(V s)) and the motional current.
    lam : ndarray of complex (3,)
        Eigenvalues per clock tick, 1.
    vec, vec_inv : ndarray of complex (3, 3)
        Eigenvectors (columns) and their inverse.
    beta_u, beta_1 : ndarray of complex (3,)
        The inputs in modal coordinates, per clock tick (per V and per A).
    tick_s : float
        One clock tick, s.
    inductance_h : float
        Series inductance of the primary loop, H.
    loop_resistance : float
        Primary loop resistance, ohm.
    turns_ratio : float
        Transformer ratio (piezo to primary), 1.
    """

    a: np.ndarray
    b_u: np.ndarray
    b_1: np.ndarray
    lam: np.ndarray
    vec: np.ndarray
    vec_inv: np.ndarray
    beta_u: np.ndarray
    beta_1: np.ndarray
    tick_s: float
    inductance_h: float
    loop_resistance: float
    turns_ratio: float

    @property
    def amps_per_volt_tick(self) -> float:
        """What one clock tick of bridge voltage does to the primary current, A/V: the
        tick over the loop inductance (the step of a dead tick's diode decision)."""
        return self.tick_s / self.inductance_h

    @classmethod
    def build(cls, network: MatchingNetwork, loop_resistance: float,
              tick_s: float) -> ModalNetwork:
        """Decompose a channel's network (loop resistance in ohm, clock tick in s)."""
        a5, b5, _ = network.state_matrices(loop_resistance)
        sel = list(ENVELOPE_STATES)
        a = a5[np.ix_(sel, sel)]
        b_u = b5[sel]
        b_1 = np.zeros(3)
        b_1[ROW_VC] = -1.0 / network.bvd[0]  # the motional current leaves the piezo node
        lam, vec = np.linalg.eig(a)
        vec_inv = np.linalg.inv(vec)
        return cls(a, b_u, b_1, lam * tick_s, vec, vec_inv, vec_inv @ b_u * tick_s,
                   vec_inv @ b_1 * tick_s, tick_s, network.inductance_h, loop_resistance,
                   network.network.turns_ratio)

    def fundamental_response(self, omega: float) -> np.ndarray:
        """``(jω − A)^{-1} b_u``: the states' phasors per volt of bridge fundamental."""
        return self._response(omega, self.b_u)

    def motional_response(self, omega: float) -> np.ndarray:
        """``(jω − A)^{-1} b_1``: the states' phasors per ampere of motional current."""
        return self._response(omega, self.b_1)

    def _response(self, omega: float, b: np.ndarray) -> np.ndarray:
        return np.linalg.solve(1j * omega * np.eye(3) - self.a, b.astype(complex))

    def to_modes(self, x: np.ndarray) -> np.ndarray:
        """Modal coordinates of a real state ``(i_L, i_m, v_c)``."""
        return self.vec_inv @ x

    def to_state(self, xi: np.ndarray) -> np.ndarray:
        """Real state ``(i_L, i_m, v_c)`` of modal coordinates (A, A, V)."""
        return (self.vec @ xi).real
