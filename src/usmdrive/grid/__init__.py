"""Sweeps at scale: grids over drive settings and parameters, run on any executor.

``build`` makes a :class:`GridSpec` from command-line texts, ``run_grid`` computes its
points (in-process, in a process pool or on dask) and streams them to a CSV file that a
later run can resume. Each point is computed from rest by :func:`compute`, the same way
whichever executor runs it.
"""

from usmdrive.grid.executors import ExecutorKind
from usmdrive.grid.point import RESULT_COLUMNS, GridResult, compute
from usmdrive.grid.runner import GridRun, StopFlag, run_grid, stop_on_signals
from usmdrive.grid.spec import Axis, GridSpec, GridTask, build, parse_param
from usmdrive.grid.store import ResultsWriter, columns, read_done, read_rows

__all__ = [
    "RESULT_COLUMNS",
    "Axis",
    "ExecutorKind",
    "GridResult",
    "GridRun",
    "GridSpec",
    "GridTask",
    "ResultsWriter",
    "StopFlag",
    "build",
    "columns",
    "compute",
    "parse_param",
    "read_done",
    "read_rows",
    "run_grid",
    "stop_on_signals",
]
