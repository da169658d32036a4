"""Plant benchmark: real-time factor of the fast integrator and its accuracy.

Scenario (10 s simulated): stator drive at 47.5 kHz, 300 Vpp, soft start over 0.1 s,
then load steps 0 → 0.1 → 0.2 → 0.3 → 0.4 N·m every 2 s. The same scenario is
integrated by :meth:`Motor.advance` (the emulator's integrator) and by scipy's Radau
at rtol 1e-8 on :meth:`Motor.rhs` (the reference); the rotor speed is compared every
10 ms. The fast
integrator's wall time is the best of :data:`REPEATS` runs, timed once the compiled
kernels are loaded (:func:`usmdrive.jit.compile_kernels`).

Radau rather than LSODA: the right-hand side is only piecewise smooth (the contact's
regimes, the set-valued bearing friction), and multistep methods carry their history
across those corners; Radau (one-step, implicit, L-stable, order 5) is the reference
that stays put. The figures are in docs/performance.md.
"""

from __future__ import annotations

import itertools
import math
import time

import numpy as np
from scipy.integrate import solve_ivp

from usmdrive import jit
from usmdrive.modes import Mode
from usmdrive.params import PlantParams
from usmdrive.plant import Drive, Motor, ideal_drive
from usmdrive.plant.motor import N_STATE, _lerp

DURATION_S = 10.0
SAMPLE_S = 0.01
RAMP_S = 0.1
LOAD_STEPS = ((2.0, 0.1), (4.0, 0.2), (6.0, 0.3), (8.0, 0.4))
#: runs of the fast integrator, the quickest timed
REPEATS = 5


def _drive_at(t: float, rest: Drive, full: Drive) -> Drive:
    d = _lerp(rest, full, t / RAMP_S) if t < RAMP_S else full
    load = 0.0
    for start, torque in LOAD_STEPS:
        if t >= start:
            load = torque
    return d._replace(load_torque=load)


def run(plant: PlantParams) -> dict[str, float]:
    """``plant_rtf``, ``plant_ref_error_pct`` and ``plant_ref_speedup`` of one run."""
    full = ideal_drive(Mode.STAT, 47500.0, 300.0)
    rest = ideal_drive(Mode.STAT, 47500.0, 0.0)
    times = np.arange(0.0, DURATION_S + 0.5 * SAMPLE_S, SAMPLE_S)
    eps = 1e-12
    jit.compile_kernels()  # the real-time factor of running, not of compiling

    # best of REPEATS: one run lasts milliseconds, a shared CPU's preemption as long
    fast_wall = math.inf
    for _ in range(REPEATS):
        motor = Motor(plant)
        fast = np.empty(times.size - 1)
        t0 = time.perf_counter()
        steps = 0
        for i, (a, b) in enumerate(itertools.pairwise(times)):
            d0 = _drive_at(a + eps, rest, full)
            d1 = _drive_at(b - eps, rest, full) if b <= RAMP_S + eps else None
            steps += motor.advance(b - a, d0, d1)
            fast[i] = motor.x[8]
        fast_wall = min(fast_wall, time.perf_counter() - t0)

    ref_motor = Motor(plant)
    t0 = time.perf_counter()
    sol = solve_ivp(
        lambda t, x: ref_motor.rhs(t, x, _drive_at(t, rest, full)),
        (0.0, DURATION_S),
        np.zeros(N_STATE),
        method="Radau",
        t_eval=times[1:],
        rtol=1e-8,
        atol=1e-13,
        max_step=SAMPLE_S / 2,
    )
    ref_wall = time.perf_counter() - t0
    ref = sol.y[8]
    err = float(np.max(np.abs(fast - ref)) / np.max(np.abs(ref)) * 100.0)
    return {
        "plant_rtf": DURATION_S / fast_wall,
        "plant_ref_error_pct": err,
        "plant_ref_speedup": ref_wall / fast_wall,
        "plant_steps": steps,
    }
