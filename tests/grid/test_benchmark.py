"""The grid benchmark: its grid, and (slow) one full measurement."""

from __future__ import annotations

import pytest

from usmdrive.benchmarks import grid as grid_bench


def test_the_benchmark_grid_has_1000_cheap_points(published) -> None:
    spec = grid_bench.grid_spec(published)
    assert spec.size == 1000
    assert [len(a.values) for a in spec.axes] == [40, 25]
    first = next(spec.tasks())
    assert (first.settings.freq_hz, first.settings.torque_nm) == (47000.0, 0.0)
    assert first.drive.value == "ideal"


@pytest.mark.slow
def test_the_benchmark_runs_every_executor_to_the_same_rows(published) -> None:
    out = grid_bench.run(published, workers=2)
    assert out["grid1000_rows"] == 1000
    assert out["grid1000_rows_identical"] is True
    for key in ("grid1000_inproc_s", "grid1000_pool_s", "grid1000_dask_s"):
        assert out[key] > 0.0
