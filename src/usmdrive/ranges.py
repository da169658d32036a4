"""Points of an arithmetic range, exact in decimal: ``0:0.4:0.1`` gives 0.3 (not 0.3000…04).

A point is ``start + index * step`` worked out on the decimal texts of the numbers (their
shortest ``repr``), then rounded once to the nearest float: the value a reader parsing
the printed decimal gets, so ``x == 0.3`` finds it. Sweep ranges and the trackers'
elapsed times (a sample count times the period) both come from here.
"""

from __future__ import annotations

import math
from decimal import Decimal


def _decimal(value: float) -> Decimal:
    return Decimal(repr(float(value)))


def range_point(start: float, step: float, index: int) -> float:
    """``start + index * step`` in decimal, as the nearest float.

    Parameters
    ----------
    start, step : float
        First point and increment (any unit; finite).
    index : int
        Which point, 0 for ``start``.
    """
    return float(_decimal(start) + index * _decimal(step))


def range_count(start: float, stop: float, step: float) -> int:
    """Number of points of the inclusive range ``start:stop:step`` (0 if none leads there).

    Exact in decimal: ``0:0.3:0.1`` has 4 points.
    """
    if step == 0 or (stop - start) * step < 0:
        return 0
    return math.floor((_decimal(stop) - _decimal(start)) / _decimal(step)) + 1
