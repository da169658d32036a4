"""Grid points of the ideal drive computed in lockstep, a batch at a time.

A point of the plant alone (``--drive ideal``) is a soft start from rest and then
windows until its mean speed is steady (:mod:`usmdrive.sweep`). The points of one mode
share the window, so a batch of them can walk the windows together: one compiled call
(:mod:`usmdrive.plant.kernel_batch`) advances every point not yet steady by one window,
then each point is judged by its own settle test, in numpy, and leaves the batch when
steady. Every point goes through the arithmetic it would go through alone, so the
results are bit for bit those of :func:`usmdrive.grid.point.compute`.
:func:`compute_batch`, what every executor runs, sends a batch's points this way.
"""

from __future__ import annotations

import numpy as np

from usmdrive import jit
from usmdrive.grid.point import GridResult, compute
from usmdrive.grid.spec import GridTask
from usmdrive.modes import Mode
from usmdrive.params import Params
from usmdrive.plant import RPM_PER_RAD_S, Motor, kernel, kernel_batch
from usmdrive.sweep import MAX_SETTLE_S, RAMP_S, STEADY_TOL, WINDOW_S, DriveKind

#: samples per window (those of ``sweep._window_means``)
WINDOW_SAMPLES = 10


def can_lockstep(task: GridTask) -> bool:
    """Whether ``task`` runs the plant alone (the power chain's engine runs point by point)."""
    return task.drive is DriveKind.IDEAL


def window_s(mode: Mode) -> float:
    """The settle window of ``mode``, s (a differential drive ripples: longer windows)."""
    return 0.5 if mode is Mode.DIFF else WINDOW_S


def _window_means(samples: np.ndarray) -> np.ndarray:
    """Mean speed, torque, power and input of each row of ``samples`` (``sweep``'s
    ``_window_means``, in its order of operations): shape (rows, 4)."""
    speeds = samples[:, kernel_batch.SAMPLE_SPEED]
    torques = samples[:, kernel_batch.SAMPLE_TORQUE]
    return np.stack([speeds.mean(axis=1), torques.mean(axis=1),
                     (speeds * torques).mean(axis=1),
                     samples[:, kernel_batch.SAMPLE_INPUT].mean(axis=1)], axis=1)


def compute_lockstep(tasks: list[GridTask]) -> list[GridResult]:
    """:func:`~usmdrive.grid.point.compute` of ``tasks`` (ideal drive, one mode), in lockstep."""
    modes = {t.settings.mode for t in tasks}
    if len(modes) != 1 or not all(can_lockstep(t) for t in tasks):
        raise ValueError("lockstep: the tasks must share one mode of the ideal drive")
    n = len(tasks)
    if n == 0:
        return []
    motors: dict[int, tuple[Params, Motor, np.ndarray]] = {}  # by id of the parameter set
    P = np.empty((n, kernel.N_PARAMS))
    D = np.empty((n, kernel.N_DRIVE))
    rest = np.empty((n, kernel.N_DRIVE))
    for i, task in enumerate(tasks):
        if id(task.params) not in motors:
            motor = Motor(task.params.plant)
            motors[id(task.params)] = (task.params, motor, kernel.pack_params(motor))
        P[i] = motors[id(task.params)][2]
        drive = task.settings.drive()
        kernel.pack_drive(drive, D[i])
        kernel.pack_drive(drive._replace(va=0j, vb=0j, vap=0j, vbp=0j), rest[i])
    motor = next(iter(motors.values()))[1]  # the step controls are the same for all
    steps = (motor.max_step, motor.min_step, motor.step_tolerance)
    K = np.tile(kernel.new_kept(), (n, 1))
    X = np.zeros((n, kernel.N_STATE))
    H = np.empty(n)
    kernel_batch.start(P, K, X, H, rest, D, RAMP_S, *steps)

    window = window_s(modes.pop())
    dt = window / WINDOW_SAMPLES
    samples = np.empty((n, kernel_batch.N_SAMPLES, WINDOW_SAMPLES))
    rows = np.arange(n)

    def advance(rows: np.ndarray) -> np.ndarray:
        out = samples[: rows.size]
        kernel_batch.window(P, K, X, H, D, rows, dt, *steps, out)
        return _window_means(out)

    # sweep._settle_windows, every point at once: they all share the elapsed time
    results = np.empty((n, 5))
    elapsed = window
    prev = advance(rows)
    while rows.size and elapsed < MAX_SETTLE_S:
        cur = advance(rows)
        elapsed += window
        speed = cur[:, 0]
        steady = (np.abs(speed - prev[rows, 0])
                  <= STEADY_TOL * np.maximum(np.abs(speed), 1e-3) + 1e-9)
        done = rows[steady]
        results[done, :4] = cur[steady]
        results[done, 4] = elapsed
        prev[rows] = cur
        rows = rows[~steady]
    results[rows, :4] = prev[rows]  # not steady within MAX_SETTLE_S: the last window
    results[rows, 4] = elapsed
    return [
        GridResult(t.index, t.coords, t.settings.phase_deg, float(r[0]) * RPM_PER_RAD_S,
                   float(r[1]), float(r[2]), float(r[3]), float(r[4]))
        for t, r in zip(tasks, results.tolist(), strict=True)
    ]


def compute_batch(tasks: list[GridTask]) -> list[GridResult]:
    """:func:`~usmdrive.grid.point.compute` over several tasks, in their order (one
    round trip to a worker).

    With the compiled kernels, the points of the ideal drive run in lockstep by mode
    (:func:`compute_lockstep`, the same numbers); with ``USMDRIVE_JIT=0`` every
    point runs alone on the reference plant.
    """
    if not jit.enabled():
        return [compute(t) for t in tasks]
    results: list[GridResult | None] = [None] * len(tasks)
    by_mode: dict[Mode, list[int]] = {}
    for i, task in enumerate(tasks):
        if can_lockstep(task):
            by_mode.setdefault(task.settings.mode, []).append(i)
        else:
            results[i] = compute(task)
    for members in by_mode.values():
        batch = compute_lockstep([tasks[i] for i in members])
        for i, result in zip(members, batch, strict=True):
            results[i] = result
    return results  # type: ignore[return-value]
