"""Every executor computes the same rows, bit for bit."""

from __future__ import annotations

import pytest

from usmdrive.grid import ExecutorKind, compute, run_grid
from usmdrive.grid.store import format_row


def _sorted_rows(path) -> list[str]:
    lines = path.read_text().splitlines()
    return sorted(lines[2:], key=lambda ln: int(ln.split(",")[0]))


@pytest.fixture(scope="module")
def dask_cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, processes=True, host="127.0.0.1",
                                  dashboard_address=None, threads_per_worker=1) as cluster:
        yield cluster


@pytest.fixture
def inproc_rows(tmp_path, tiny) -> list[str]:
    run = run_grid(tiny, tmp_path / "inproc.csv")
    assert (run.computed, run.skipped, run.interrupted) == (8, 0, False)
    return _sorted_rows(tmp_path / "inproc.csv")


def test_inproc_rows_are_the_point_function(tiny, inproc_rows) -> None:
    expected = [format_row(tiny, compute(t)).rstrip("\n") for t in tiny.tasks()]
    assert inproc_rows == expected
    speeds = [float(r.split(",")[5]) for r in inproc_rows]
    assert all(s > 10.0 for s in speeds)  # the stator turns at every point of this grid


def test_pool_rows_equal_inproc(tmp_path, tiny, inproc_rows) -> None:
    run = run_grid(tiny, tmp_path / "pool.csv", executor=ExecutorKind.POOL, workers=2)
    assert run.computed == 8
    assert _sorted_rows(tmp_path / "pool.csv") == inproc_rows


def test_pool_batches_give_the_same_rows(tmp_path, tiny, inproc_rows) -> None:
    run_grid(tiny, tmp_path / "pool3.csv", executor=ExecutorKind.POOL, workers=2, batch=3)
    assert _sorted_rows(tmp_path / "pool3.csv") == inproc_rows


def test_dask_rows_equal_inproc(tmp_path, tiny, inproc_rows, dask_cluster) -> None:
    run = run_grid(tiny, tmp_path / "dask.csv", executor=ExecutorKind.DASK,
                   scheduler=dask_cluster.scheduler_address)
    assert run.computed == 8
    assert _sorted_rows(tmp_path / "dask.csv") == inproc_rows


def test_resume_in_process_computes_only_the_missing_points(tmp_path, tiny, inproc_rows) -> None:
    path = tmp_path / "part.csv"
    seen = []
    run = run_grid(tiny, path, stop=None, on_result=lambda r: seen.append(r.index))
    assert len(seen) == 8
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:2] + lines[2:5]) + "\n")  # keep points 0, 1, 2
    seen.clear()
    run = run_grid(tiny, path, resume=True, on_result=lambda r: seen.append(r.index))
    assert (run.skipped, run.computed) == (3, 5)
    assert seen == [3, 4, 5, 6, 7]
    assert _sorted_rows(path) == inproc_rows


def test_chain_points_are_the_same_in_a_fresh_process(tmp_path, published) -> None:
    from usmdrive.grid import build
    from usmdrive.modes import Mode

    # through the engine and power chain; the pool's processes start with no caches
    spec = build(published, Mode.DUAL, settings={"torque": "0,0.3"},
                 param_axes=["power.network.turns_ratio=4.434"])
    run_grid(spec, tmp_path / "a.csv")
    run_grid(spec, tmp_path / "b.csv", executor=ExecutorKind.POOL, workers=2)
    rows = _sorted_rows(tmp_path / "a.csv")
    assert rows == _sorted_rows(tmp_path / "b.csv")
    from usmdrive.grid import read_rows

    speeds = {r["torque_nm"]: r["speed_rpm"] for r in read_rows(tmp_path / "a.csv")}
    assert speeds[0.0] > 40.0 > speeds[0.3] > 30.0  # dual: about 46 and 36 rpm


def test_a_pool_run_outlasts_the_workers_parent_check(tmp_path, published) -> None:
    # The workers' watch for a killed sweep checks every PARENT_CHECK_S (1 s); it once
    # took the fork server for a departed sweep and every worker quit at its first
    # check, so any pool run longer than a second broke (BrokenProcessPool).
    from usmdrive.grid import build
    from usmdrive.grid.executors import PARENT_CHECK_S
    from usmdrive.grid.spec import DriveKind
    from usmdrive.modes import Mode

    # DIFF points through the power chain, each averaged over a 0.5 s window (ideal-drive
    # points run a thousand a second)
    spec = build(published, Mode.DIFF, drive=DriveKind.CHAIN,
                 settings={"freq": "47400,47600", "torque": "0:0.35:0.05"})
    import time

    start = time.perf_counter()
    run = run_grid(spec, tmp_path / "long.csv", executor=ExecutorKind.POOL, workers=2)
    assert time.perf_counter() - start > 1.5 * PARENT_CHECK_S  # it did outlast a check
    assert run.computed == spec.size and not run.interrupted
