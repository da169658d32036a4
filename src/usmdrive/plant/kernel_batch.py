"""Many motors in lockstep: one compiled call advances a whole batch of them.

Each motor of a batch is a row of four arrays — parameters ``P`` (:func:`kernel.pack_params`),
kept state ``K``, state ``X`` and next adaptive step ``H`` — and runs under its own held
drive (a row of ``D``). The rows never interact: each goes through exactly the
arithmetic :meth:`Motor.advance` and :meth:`Motor.outputs` of :mod:`usmdrive.plant.kernel`
do, so a motor of a batch follows the trajectory it would alone, bit for bit. What the
batch saves is the Python around every step: one call per window of the whole batch.
"""

from __future__ import annotations

import numpy as np

from usmdrive import jit
from usmdrive.plant import kernel

#: rows of a window's samples: speed (rad/s), shaft torque (N·m), piezo input power (W)
SAMPLE_SPEED, SAMPLE_TORQUE, SAMPLE_INPUT = 0, 1, 2
N_SAMPLES = 3


@jit.njit
def piezo_power(d: np.ndarray, out: np.ndarray) -> float:
    """Real power into the four piezo groups, W, of drive ``d`` and ``motor_outputs``'
    array ``out`` (``sweep.piezo_power_w``, summed in the same order)."""
    total = 0.0
    for i in range(4):
        v = complex(d[1 + 2 * i], d[2 + 2 * i])
        cur = complex(out[kernel.O_GROUP + 2 * i], out[kernel.O_GROUP + 2 * i + 1])
        total += 0.5 * (v * cur.conjugate()).real
    return total


@jit.njit
def start(P: np.ndarray, K: np.ndarray, X: np.ndarray, H: np.ndarray, rest: np.ndarray,
          D: np.ndarray, ramp_s: float, max_step: float, min_step: float,
          step_tolerance: float) -> None:
    """Ramp every motor over ``ramp_s`` s from drive row ``rest`` to ``D`` (a soft start
    from rest, ``Motor.advance`` with a ``drive_end``); its next step into ``H``."""
    for i in range(X.shape[0]):
        _, h = kernel.motor_advance(P[i], K[i], X[i], ramp_s, rest[i], D[i], True,
                                    min_step, max_step, min_step, step_tolerance)
        H[i] = h


@jit.njit
def window(P: np.ndarray, K: np.ndarray, X: np.ndarray, H: np.ndarray, D: np.ndarray,
           rows: np.ndarray, dt: float, max_step: float, min_step: float,
           step_tolerance: float, samples: np.ndarray) -> None:
    """Advance the motors ``rows`` by ``samples.shape[2]`` spans of ``dt`` s each under
    their held drives, sampling after each span.

    ``samples[j, :, s]`` is (speed rad/s, shaft torque N·m, piezo input power W) of
    motor ``rows[j]`` after span ``s`` (:data:`SAMPLE_SPEED` ...).
    """
    out = np.empty(kernel.N_OUTPUTS)
    for j in range(rows.size):
        i = rows[j]
        p, k, x, d = P[i], K[i], X[i], D[i]
        h = H[i]
        for s in range(samples.shape[2]):
            _, h = kernel.motor_advance(p, k, x, dt, d, d, False, h, max_step, min_step,
                                        step_tolerance)
            kernel.motor_outputs(p, k, x, d, out)
            samples[j, SAMPLE_SPEED, s] = out[0]
            samples[j, SAMPLE_TORQUE, s] = out[1]
            samples[j, SAMPLE_INPUT, s] = piezo_power(d, out)
        H[i] = h


def _warm_up() -> None:
    """Run both kernels once on a small batch (the plant kernel's warm-up parameters)."""
    p = kernel.warm_up_params()
    P = np.stack([p, p])
    P[1, kernel.C_POINT] = 1.0
    K = np.stack([kernel.new_kept(), kernel.new_kept()])
    X = np.zeros((2, kernel.N_STATE))
    H = np.zeros(2)
    rest, drive = kernel.warm_up_drives()
    D = np.stack([drive, drive])
    start(P, K, X, H, np.stack([rest, rest]), D, 1e-3, 5e-2, 2e-5, 8e-3)
    window(P, K, X, H, D, np.arange(2), 1e-4, 5e-2, 2e-5, 8e-3,
           np.empty((2, N_SAMPLES, 2)))


jit.register_warmup("usmdrive.plant.kernel_batch", _warm_up)
