"""The results file: exact round trip, a cut-short row dropped, another grid refused."""

from __future__ import annotations

import math

import pytest

from usmdrive.errors import UsageError
from usmdrive.grid import GridResult, ResultsWriter, build, columns, read_done, read_rows
from usmdrive.grid.store import MAGIC
from usmdrive.modes import Mode
from usmdrive.sweep import DriveKind


def _result(index: int, coords) -> GridResult:
    # awkward floats: they must read back bit for bit
    return GridResult(index, coords, 0.0, 1 / 3, 0.1 + 0.2, math.pi * 1e-7, math.nan, 0.15)


def test_rows_read_back_exactly(tmp_path, tiny) -> None:
    path = tmp_path / "g.csv"
    tasks = list(tiny.tasks())
    with ResultsWriter(path, tiny, append=False) as w:
        for t in (tasks[3], tasks[0]):
            w.write(_result(t.index, t.coords))
    lines = path.read_text().splitlines()
    assert lines[0].startswith(MAGIC)
    assert lines[1].split(",") == list(columns(tiny))
    rows = read_rows(path)
    assert [r["index"] for r in rows] == [3.0, 0.0]
    assert rows[0]["speed_rpm"] == 1 / 3
    assert rows[0]["shaft_torque_nm"] == 0.1 + 0.2
    assert rows[0]["power_w"] == math.pi * 1e-7
    assert math.isnan(rows[0]["input_power_w"])
    assert read_done(path, tiny) == frozenset({0, 3})


def test_a_row_cut_short_by_a_kill_is_dropped(tmp_path, tiny) -> None:
    path = tmp_path / "g.csv"
    tasks = list(tiny.tasks())
    with ResultsWriter(path, tiny, append=False) as w:
        w.write(_result(0, tasks[0].coords))
    whole = path.read_text()
    with open(path, "a") as fh:
        fh.write("1,140.0,47400.0,0.2,0.0,25.1")  # no newline: the process died here
    assert read_done(path, tiny) == frozenset({0})
    assert path.read_text() == whole
    with ResultsWriter(path, tiny, append=True) as w:  # appending goes on after the cut
        w.write(_result(1, tasks[1].coords))
    assert read_done(path, tiny) == frozenset({0, 1})


def test_a_missing_or_headerless_file_has_nothing_done(tmp_path, tiny) -> None:
    assert read_done(tmp_path / "none.csv", tiny) == frozenset()
    half = tmp_path / "half.csv"
    half.write_text(MAGIC + '{"format"')
    assert read_done(half, tiny) == frozenset()


def test_a_file_of_another_grid_is_refused(tmp_path, tiny, published) -> None:
    path = tmp_path / "g.csv"
    with ResultsWriter(path, tiny, append=False) as w:
        w.write(_result(0, next(tiny.tasks()).coords))
    other = build(published, Mode.STAT, drive=DriveKind.IDEAL,
                  settings={"freq": "47400,47600", "torque": "0,0.3"},
                  param_axes=["contact.preload_n=140,160"])
    with pytest.raises(UsageError, match=r"another grid \(differs in: axes\)"):
        read_done(path, other)
    chain = build(published, Mode.DUAL, settings={"freq": "47400,47600", "torque": "0,0.2"},
                  param_axes=["contact.preload_n=140,160"])
    with pytest.raises(UsageError, match="differs in: drive, mode"):
        read_done(path, chain)


def test_rows_off_the_grid_are_refused(tmp_path, tiny) -> None:
    path = tmp_path / "g.csv"
    with ResultsWriter(path, tiny, append=False) as w:
        w.write(_result(1, (140.0, 47400.0, 0.0)))  # point 1 is at 0.2 N*m, not 0
    with pytest.raises(UsageError, match="point 1 has coordinates"):
        read_done(path, tiny)
    path.write_text("index,speed\n0,1\n")
    with pytest.raises(UsageError, match="not a usmdrive grid results file"):
        read_done(path, tiny)
