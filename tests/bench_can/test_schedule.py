"""Broadcast schedule: instances due at whole multiples of each period, listed once."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from usmdrive.bench.can import BroadcastSchedule
from usmdrive.bench.can.schedule import MAX_BURST
from usmdrive.errors import UsageError


def test_first_instance_is_one_period_after_the_origin() -> None:
    schedule = BroadcastSchedule({"fast": 0.01, "slow": 0.1}, origin_s=2.0)
    assert schedule.due(2.0) == []
    assert schedule.due(2.009) == []
    assert schedule.due(2.01) == [(pytest.approx(2.01), "fast")]
    assert schedule.next_due("slow") == pytest.approx(2.1)


def test_a_long_step_lists_every_instance_in_time_order_once() -> None:
    schedule = BroadcastSchedule({"fast": 0.01, "slow": 0.1})
    due = schedule.due(0.2)
    assert [name for _, name in due].count("fast") == 20
    assert [name for _, name in due].count("slow") == 2
    stamps = [stamp for stamp, _ in due]
    assert stamps == sorted(stamps)
    assert_allclose([s for s, n in due if n == "slow"], [0.1, 0.2], atol=1e-12)
    # at equal times the declared order holds
    at_tenth = [n for s, n in due if abs(s - 0.1) < 1e-12]
    assert at_tenth == ["fast", "slow"]
    assert schedule.due(0.2) == []
    assert [n for _, n in schedule.due(0.21)] == ["fast"]


def test_engine_times_made_of_whole_periods_hit_every_due_time() -> None:
    # the engine's time is ticks * 1 ms; 0.001 * k is not always k / 1000 exactly
    schedule = BroadcastSchedule({"fast": 0.01})
    count = sum(len(schedule.due(k * 0.001)) for k in range(1, 10_001))
    assert count == 1000


def test_restart_begins_again_from_the_new_origin() -> None:
    schedule = BroadcastSchedule({"fast": 0.01})
    schedule.due(5.0)
    schedule.restart(0.0)
    assert len(schedule.due(0.05)) == 5


def test_a_huge_gap_is_capped_and_the_skipped_instances_counted() -> None:
    schedule = BroadcastSchedule({"fast": 0.01})
    due = schedule.due(100.0)
    assert len(due) == MAX_BURST
    assert schedule.skipped == 10_000 - MAX_BURST
    assert due[-1][0] == pytest.approx(100.0)


def test_non_positive_periods_are_refused() -> None:
    with pytest.raises(UsageError, match="positive"):
        BroadcastSchedule({"bad": 0.0})
