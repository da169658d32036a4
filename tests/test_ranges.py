"""Range points and reported times carry no float noise: ``0:0.4:0.1`` holds 0.3 exactly.

Readers compare what they read with the decimal they typed (``df.torque_nm == 0.3``), so
the sweep's JSON, a grid's CSV (rows and header) and ``usmdrive track``'s lock time are
checked as a user reads them: ``json``, ``csv`` and ``numpy.genfromtxt``.
"""

from __future__ import annotations

import csv
import json
import subprocess
import sys

import numpy as np
import pytest

from usmdrive import cli
from usmdrive.ranges import range_count, range_point
from usmdrive.sweep import parse_values


@pytest.mark.parametrize(
    ("text", "values"),
    [
        ("0:0.4:0.1", [0.0, 0.1, 0.2, 0.3, 0.4]),
        ("0:1:0.3", [0.0, 0.3, 0.6, 0.9]),
        ("-180:180:45", [-180.0, -135.0, -90.0, -45.0, 0.0, 45.0, 90.0, 135.0, 180.0]),
        ("0.7:0.1:-0.2", [0.7, 0.5, 0.3, 0.1]),
        ("1e-4:5e-4:1e-4", [1e-4, 2e-4, 3e-4, 4e-4, 5e-4]),
        ("47500:47300:-100,47400", [47500.0, 47400.0, 47300.0, 47400.0]),
    ],
)
def test_range_points_are_the_decimals_typed(text, values) -> None:
    got = parse_values(text, "x")
    assert got == values
    assert [repr(v) for v in got] == [repr(v) for v in values]


def test_range_count_is_exact() -> None:
    assert range_count(0.0, 0.3, 0.1) == 4  # (0.3 - 0) / 0.1 is 2.9999999999999996 in floats
    assert range_count(0.0, 1.0, 0.1) == 11
    assert range_count(0.0, 1.0, -0.1) == 0
    assert range_point(0.0, 0.02, 20) == 0.4  # 20 float additions of 0.02 give 0.4000000000000001


@pytest.mark.parametrize(
    ("kind", "option", "text", "values"),
    [
        ("load", "--torque", "0:0.4:0.1", [0.0, 0.1, 0.2, 0.3, 0.4]),
        ("phase", "--phase", "-180:180:90", [-180.0, -90.0, 0.0, 90.0, 180.0]),
    ],
)
def test_sweep_json_holds_the_typed_values(kind, option, text, values, capsys) -> None:
    argv = [
        "sweep",
        kind,
        "--mode",
        "DUAL",
        "--drive",
        "ideal",
        option,
        text,
        "--format",
        "json",
        "--quiet",
    ]
    assert cli.main(argv) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    column = {"--torque": "torque_nm", "--phase": "phase_deg"}[option]
    assert [r[column] for r in rows] == values


def test_grid_csv_rows_and_header_hold_the_typed_values(tmp_path) -> None:
    out = tmp_path / "g.csv"
    argv = [
        "sweep",
        "grid",
        "--mode",
        "STAT",
        "--drive",
        "ideal",
        "--executor",
        "inproc",
        "--freq",
        "47400,47600",
        "--torque",
        "0:0.4:0.1",
        "--out",
        str(out),
        "--quiet",
    ]
    assert cli.main(argv) == 0
    text = out.read_text()
    assert "0000000000" not in text and "9999999999" not in text.split("\n", 2)[1]
    header = json.loads(text.splitlines()[0].split(" ", 2)[2])
    assert dict(header["axes"])["torque_nm"] == [0.0, 0.1, 0.2, 0.3, 0.4]
    with open(out, newline="") as fh:
        next(fh)
        rows = list(csv.DictReader(fh))
    assert sorted(float(r["torque_nm"]) for r in rows if float(r["torque_nm"]) == 0.3) == [0.3] * 2
    table = np.genfromtxt(out, delimiter=",", names=True, skip_header=1)
    assert np.count_nonzero(table["torque_nm"] == 0.3) == 2
    assert np.count_nonzero(table["torque_nm"] == 0.1) == 2


@pytest.fixture
def virtual_port(tmp_path):
    with open(tmp_path / "serve.err", "w") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"],
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
        )
    try:
        port = proc.stdout.readline().strip()
        assert port, (tmp_path / "serve.err").read_text()
        yield port
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def test_track_lock_time_is_a_whole_number_of_periods(virtual_port) -> None:
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "usmdrive",
            "track",
            virtual_port,
            "--virtual",
            "--json",
            "--duration",
            "1",
            "--method",
            "speed",
            "--target",
            "30",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    summary = json.loads(done.stdout)
    lock = summary["lock_time_s"]
    # late enough that summed periods drift (0.02 added 20 times is 0.4000000000000001)
    assert lock is not None and 0.35 < lock < 1.0
    count = round(lock / 0.02)
    assert repr(lock) == repr(range_point(0.0, 0.02, count)) == repr(round(count * 0.02, 2))
