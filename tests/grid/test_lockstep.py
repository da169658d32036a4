"""Grid points of the ideal drive in lockstep equal the same points computed alone."""

from __future__ import annotations

import pytest

from usmdrive.grid import build, compute
from usmdrive.grid.lockstep import compute_batch, compute_lockstep
from usmdrive.modes import Mode
from usmdrive.sweep import DriveKind


@pytest.mark.parametrize("mode", list(Mode))
def test_lockstep_points_equal_the_point_function(published, mode) -> None:
    # two preloads (a parameter axis: the batch mixes parameter sets), a stalling load
    # and loads that settle after different numbers of windows
    spec = build(published, mode, drive=DriveKind.IDEAL,
                 settings={"freq": "47300,47700", "torque": "0,0.45,2"},
                 param_axes=["contact.preload_n=140,160"])
    tasks = list(spec.tasks())
    alone = [compute(t) for t in tasks]
    together = compute_lockstep(tasks)
    assert together == alone  # every field, bit for bit
    assert len({r.settle_s for r in alone}) > 1  # points left the batch at different windows
    assert any(r.speed_rpm == 0.0 for r in alone)  # and one stalled from rest
    assert any(r.speed_rpm > 1.0 for r in alone)


def test_a_mixed_batch_keeps_its_order(published) -> None:
    ideal = build(published, Mode.DUAL, drive=DriveKind.IDEAL, settings={"torque": "0,0.1"})
    stat = build(published, Mode.STAT, drive=DriveKind.IDEAL, settings={"torque": "0.05"})
    tasks = [*ideal.tasks(), *stat.tasks()]
    tasks = [tasks[1], tasks[2], tasks[0]]  # two modes interleaved
    assert compute_batch(tasks) == [compute(t) for t in tasks]


def test_automatic_batches_are_many_points_but_several_tasks_a_worker() -> None:
    from usmdrive.grid.executors import MAX_AUTO_BATCH, auto_batch

    assert auto_batch(1000, 2) == MAX_AUTO_BATCH  # the benchmark grid: 16 tasks of 64
    assert auto_batch(16, 2) == 2  # a small grid still spreads over both workers
    assert auto_batch(3, 8) == 1
