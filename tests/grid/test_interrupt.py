"""An interrupted grid keeps its rows; a resume computes only what is missing.

The sweep runs in a subprocess: stopped by Ctrl-C (SIGINT, exit 130) after a few rows,
resumed and killed outright (SIGKILL) after a few more, resumed to the end. The
``--log`` of each run lists the points it computed: no point is computed twice, and the
final rows equal an uninterrupted run's.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

from usmdrive.grid import build, run_grid
from usmdrive.modes import Mode
from usmdrive.sweep import DriveKind

#: DIFF points through the power chain, one at a time (about 0.6 s each on 2 cores):
#: slow enough to stop a run midway (ideal-drive points run in lockstep batches, a
#: thousand a second)
#: the torques of the grid, N·m: six, so that a run stopped after 3 rows and one killed
#: 3 rows later leave points for the last run
TORQUES = "0:0.25:0.05"
GRID = ["sweep", "grid", "--mode", "DIFF", "--drive", "chain", "--freq", "47400,47600",
        "--torque", TORQUES, "--quiet"]
POINTS = 2 * 6


def _rows(path: Path) -> list[str]:
    """Complete rows only (a row a kill cut short has no newline yet)."""
    if not path.exists():
        return []
    return path.read_text().split("\n")[2:-1]


def _start(out: Path, log: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "usmdrive", *GRID, "--out", str(out),
                             "--log", str(log), *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _stop_after(proc: subprocess.Popen, out: Path, rows: int, sig: int) -> None:
    deadline = time.monotonic() + 120
    try:
        while len(_rows(out)) < rows:
            assert proc.poll() is None, f"finished before {rows} rows: {proc.stderr.read()}"
            assert time.monotonic() < deadline
            time.sleep(0.01)
    except BaseException:
        proc.kill()  # and its pool workers follow it (they watch their parent)
        proc.communicate()
        raise
    proc.send_signal(sig)


def _logged(log: Path) -> list[int]:
    return [int(ln.split("\t")[0]) for ln in log.read_text().splitlines()]


def test_interrupted_and_resumed_grid_equals_an_uninterrupted_one(tmp_path, published) -> None:
    out = tmp_path / "grid.csv"
    logs = [tmp_path / f"run{i}.log" for i in range(3)]

    first = _start(out, logs[0])
    _stop_after(first, out, 3, signal.SIGINT)
    _, err = first.communicate(timeout=120)
    assert first.returncode == 130, err
    assert "interrupted" in err and "--resume" in err
    after_int = _rows(out)
    assert 3 <= len(after_int) < POINTS
    # Ctrl-C finishes the running point and writes it: every computed point is recorded
    assert sorted(_logged(logs[0])) == sorted(int(r.split(",")[0]) for r in after_int)

    second = _start(out, logs[1], "--resume")
    _stop_after(second, out, len(after_int) + 3, signal.SIGKILL)
    second.communicate(timeout=120)
    assert second.returncode == -signal.SIGKILL
    after_kill = _rows(out)
    assert len(after_kill) < POINTS

    third = _start(out, logs[2], "--resume")
    _, err = third.communicate(timeout=120)
    assert third.returncode == 0, err

    computed = [i for log in logs for i in _logged(log)]
    assert sorted(computed) == list(range(POINTS)), "a point computed twice or never"
    assert set(_logged(logs[2])).isdisjoint(int(r.split(",")[0]) for r in after_kill)

    spec = build(published, Mode.DIFF, drive=DriveKind.CHAIN,
                 settings={"freq": "47400,47600", "torque": TORQUES})
    reference = tmp_path / "reference.csv"
    run_grid(spec, reference)
    assert out.read_text().splitlines()[:2] == reference.read_text().splitlines()[:2]
    assert sorted(_rows(out)) == sorted(_rows(reference))


def test_ctrl_c_on_a_pool_keeps_every_computed_point(tmp_path) -> None:
    out = tmp_path / "pool.csv"
    log = tmp_path / "pool.log"
    proc = _start(out, log, "--executor", "pool", "--workers", "2")
    _stop_after(proc, out, 3, signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    rows = _rows(out)
    assert 3 <= len(rows) < POINTS
    # the points running at Ctrl-C were finished and written, none was lost
    assert sorted(_logged(log)) == sorted(int(r.split(",")[0]) for r in rows)
    assert f"{len(rows)} of {POINTS} points" in err


def test_pool_workers_do_not_outlive_a_killed_sweep(tmp_path) -> None:
    # A parent killed outright stays a zombie until it is reaped, and whoever reaps it
    # may wait for the pipes its workers inherited: the workers must notice on their own.
    out = tmp_path / "grid.csv"
    proc = _start(out, tmp_path / "run.log", "--executor", "pool", "--workers", "2")
    _stop_after(proc, out, 2, signal.SIGKILL)
    started = time.monotonic()
    proc.communicate(timeout=30)  # returns once every holder of its pipes has exited
    assert time.monotonic() - started < 10.0
