"""A scenario that keeps the engine busy: steps that take wall time whatever the kernels.

Tests of what a host sees while a ``SYST:STEP`` runs (timeouts, late replies, a stop
cutting it short) need a step that outlasts their timeouts. In a quiet stretch the
engine runs minutes of simulated time in milliseconds; a load that changes every
``EVERY_S`` is a breakpoint the engine must stop at, so a step costs at least one tick
per breakpoint.
"""

from __future__ import annotations

from pathlib import Path

from usmdrive.sim.scenario import write_scenario

#: simulated time between two load changes, s
EVERY_S = 0.01


def write_busy_scenario(path: Path, duration_s: float) -> Path:
    """A scenario whose brake load alternates 0.05/0.15 N·m every ``EVERY_S`` for
    ``duration_s`` of simulated time (s); returns ``path``."""
    count = int(duration_s / EVERY_S) + 1
    load = [(i * EVERY_S, 0.05 if i % 2 else 0.15) for i in range(count)]
    return write_scenario(path, load=load)
