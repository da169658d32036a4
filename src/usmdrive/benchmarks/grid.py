"""Grid benchmark: one 1000-point grid in-process, on a process pool and on dask.

A point is one :func:`usmdrive.grid.compute` call: the stator alone from rest with an
ideal drive (the plant, no power chain), a 0.1 s soft start to the point's frequency
and load, then 0.05 s windows until the mean speed is steady (0.1–0.2 s simulated).
The grid is 40 frequencies (47.000–47.975 kHz) by 25 load torques (0–0.48 N·m). Each
executor writes its rows to a CSV as the CLI does; the dask figure is the grid alone on
a :class:`distributed.LocalCluster` already started (its start-up is reported apart).
The three files must hold the same rows, bit for bit.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

from usmdrive import jit
from usmdrive.grid import ExecutorKind, GridSpec, build, run_grid
from usmdrive.modes import Mode
from usmdrive.params import Params
from usmdrive.sweep import DriveKind

FREQS = "47000:47975:25"  #: 40 frequencies, Hz
TORQUES = "0:0.48:0.02"  #: 25 load torques, N·m


def grid_spec(params: Params) -> GridSpec:
    """The benchmark's 1000-point grid."""
    spec = build(params, Mode.STAT, drive=DriveKind.IDEAL,
                 settings={"freq": FREQS, "torque": TORQUES})
    assert spec.size == 1000
    return spec


def _rows(path: Path) -> list[str]:
    return sorted(path.read_text().splitlines()[2:])


def run(params: Params, workers: int | None = None) -> dict[str, float | int | bool]:
    """``grid1000_inproc_s``, ``grid1000_pool_s``, ``grid1000_dask_s`` (wall seconds) and
    ``grid1000_points_per_s`` (points a wall second in-process, on one core).

    The compiled kernels are loaded first: compiling them is not the grid's time.

    Also the CPU seconds of the in-process run and the 1-minute load average before the
    runs: on a shared machine the wall times say little about the speed-up without them.
    """
    import distributed

    spec = grid_spec(params)
    jit.compile_kernels()
    workers = workers or os.cpu_count() or 1
    out: dict[str, float | int | bool] = {"grid1000_workers": workers,
                                          "grid1000_loadavg_1min": os.getloadavg()[0]}
    with tempfile.TemporaryDirectory() as tmp:
        files = {kind: Path(tmp) / f"{kind.value}.csv" for kind in ExecutorKind}
        start, cpu = time.perf_counter(), time.process_time()
        run_grid(spec, files[ExecutorKind.INPROC])
        out["grid1000_inproc_s"] = time.perf_counter() - start
        out["grid1000_inproc_cpu_s"] = time.process_time() - cpu
        out["grid1000_points_per_s"] = spec.size / out["grid1000_inproc_s"]
        start = time.perf_counter()
        run_grid(spec, files[ExecutorKind.POOL], executor=ExecutorKind.POOL, workers=workers)
        out["grid1000_pool_s"] = time.perf_counter() - start
        start = time.perf_counter()
        with distributed.LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                      host="127.0.0.1", dashboard_address=None) as cluster:
            out["dask_cluster_start_s"] = time.perf_counter() - start
            start = time.perf_counter()
            run_grid(spec, files[ExecutorKind.DASK], executor=ExecutorKind.DASK,
                     scheduler=cluster.scheduler_address)
            out["grid1000_dask_s"] = time.perf_counter() - start
        reference = _rows(files[ExecutorKind.INPROC])
        out["grid1000_rows_identical"] = all(_rows(f) == reference for f in files.values())
        out["grid1000_rows"] = len(reference)
    return out
