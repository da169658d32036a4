"""The matrix exponential of the exact network steps, with scipy loaded at first use.

Only the switch-exact chain and the envelope chain's held-input steps need
``scipy.linalg.expm``; the envelope engine that ``usmdrive serve`` runs by default never
calls it. Importing ``scipy.linalg`` takes about as long as the rest of the start's
imports but numba's together, so every process that does not need it skips it.
"""

from __future__ import annotations

import numpy as np

__all__ = ["expm"]


def expm(matrix: np.ndarray) -> np.ndarray:
    """``scipy.linalg.expm(matrix)`` (square, real or complex), scipy imported on first call."""
    from scipy.linalg import expm as scipy_expm  # a dictionary look-up after the first call

    return scipy_expm(matrix)
