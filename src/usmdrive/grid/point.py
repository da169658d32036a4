"""Computing one grid point: a fresh motor from rest to steady running.

A grid point never inherits another point's state (unlike ``usmdrive sweep
load|freq|phase``, which moves one motor through its settings as a bench operator
would): it is a soft start from rest at its own setting, then windows until the mean
speed is steady (:mod:`usmdrive.sweep`). So a point is a pure function of its task, and
the same task gives bit-identical numbers in-process, in a process pool or on a dask
worker. A point whose setting is beyond stall from rest reads 0 rpm, even where a
motor already turning would keep turning (the pull-out hysteresis).
"""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.grid.spec import GridTask
from usmdrive.sweep import run_settings

#: result columns of a row, after the key columns (``phase_deg`` is added when it is not
#: an axis)
RESULT_COLUMNS = ("speed_rpm", "shaft_torque_nm", "power_w", "input_power_w", "settle_s")


@dataclass(frozen=True)
class GridResult:
    """The steady running at one grid point.

    Attributes
    ----------
    index : int
        The point's index in its grid.
    coords : tuple of float or int
        The point's axis values.
    phase_deg : float
        φ used, degrees (the best phase when the grid left it open).
    speed_rpm : float
        Mean rotor speed, rpm.
    shaft_torque_nm : float
        Mean shaft torque at the dynamometer, N·m.
    power_w : float
        Mean mechanical output power, W.
    input_power_w : float
        Mean electrical input power, W (12 V supply with the chain, piezo power ideal).
    settle_s : float
        Simulated time to settle after the soft start, s.
    """

    index: int
    coords: tuple[float | int, ...]
    phase_deg: float
    speed_rpm: float
    shaft_torque_nm: float
    power_w: float
    input_power_w: float
    settle_s: float

    def values(self) -> tuple[float, ...]:
        """The result columns in :data:`RESULT_COLUMNS` order."""
        return (self.speed_rpm, self.shaft_torque_nm, self.power_w, self.input_power_w,
                self.settle_s)


def compute(task: GridTask) -> GridResult:
    """Run grid point ``task`` from rest to steady running.

    Module-level (picklable by reference) so process pools and dask workers can run it.
    """
    (point,) = run_settings(task.params, [task.settings], task.drive, ripple=False)
    return GridResult(
        task.index,
        task.coords,
        task.settings.phase_deg,
        point.speed_rpm,
        point.torque_nm,
        point.power_w,
        point.input_power_w,
        point.settle_s,
    )
