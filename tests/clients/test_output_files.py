"""The scope's files as standard readers take them: ``csv``, ``numpy.genfromtxt`` and vcdvcd.

``usmdrive scope`` runs once (a subprocess, as a user runs it) at a stride of one clock
tick, so every gate edge of ``gates.vcd`` must fall on a CSV row where that gate column
changes, and both files must cover the same window on the same time base.
"""

from __future__ import annotations

import csv
import datetime
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import vcdvcd

CLOCK_HZ = 100e6
#: two PWM periods of the drive at 47.5 kHz, sampled at every tick
SCOPE = [
    "scope",
    "--mode",
    "DUAL",
    "--phase",
    "-30",
    "--torque",
    "0.1",
    "--window",
    "4.2e-5",
    "--stride",
    "1",
]


@pytest.fixture(scope="module")
def capture(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("scope") / "run"
    done = subprocess.run(
        [sys.executable, "-m", "usmdrive", *SCOPE, "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    return out


def _csv_rows(path: Path) -> tuple[list[str], np.ndarray]:
    with open(path, newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = [[float(cell) for cell in row] for row in reader]
    return header, np.array(rows)


def test_csv_module_reads_one_header_and_numeric_rows(capture) -> None:
    header, rows = _csv_rows(capture / "waveforms.csv")
    assert header[:5] == ["t_s", "vA_v", "vB_v", "vAp_v", "vBp_v"]
    assert {"vbrA_v", "iA_a", "ibusBp_a", "gA_a_hi", "gBp_b_lo"} <= set(header)
    assert len(header) == 33 and rows.shape == (4210, 33)  # 2 periods of 2105 ticks
    assert np.all(np.diff(rows[:, 0]) > 0)
    for c in range(1, 5):  # 300 Vpp at the piezo: +-150 V
        assert 140.0 < rows[:, c].max() < 160.0 and -160.0 < rows[:, c].min() < -140.0


def test_genfromtxt_names_true_takes_the_header_as_is(capture) -> None:
    header, rows = _csv_rows(capture / "waveforms.csv")
    table = np.genfromtxt(capture / "waveforms.csv", delimiter=",", names=True)
    assert list(table.dtype.names) == header
    assert table.shape == (rows.shape[0],)
    assert not np.isnan(table["t_s"]).any()
    np.testing.assert_array_equal(table["t_s"], rows[:, 0])
    np.testing.assert_array_equal(table["gA_a_hi"], rows[:, header.index("gA_a_hi")])


def test_sidecar_describes_the_window_and_every_column(capture) -> None:
    meta = json.loads((capture / "waveforms.json").read_text())
    header, rows = _csv_rows(capture / "waveforms.csv")
    assert set(meta["columns"]) == set(header)
    assert meta["mode"] == "DUAL" and meta["phase_deg"] == -30.0 and meta["torque_nm"] == 0.1
    assert meta["stride_ticks"] == 1
    assert meta["window_start_s"] == rows[0, 0]
    # the last row is one tick before the window's end
    assert round(rows[-1, 0] * CLOCK_HZ) + 1 == meta["window_end_tick"]
    assert meta["window_end_tick"] - meta["window_start_tick"] == 2 * 2105
    recorded = datetime.datetime.fromisoformat(meta["date"])
    assert abs(datetime.datetime.now(datetime.UTC) - recorded) < datetime.timedelta(hours=1)


def test_vcdvcd_edges_fall_where_the_csv_gate_columns_change(capture) -> None:
    header, rows = _csv_rows(capture / "waveforms.csv")
    meta = json.loads((capture / "waveforms.json").read_text())
    vcd = vcdvcd.VCDVCD(str(capture / "gates.vcd"))
    assert float(vcd.timescale["timescale"]) == 1 / CLOCK_HZ  # one unit per clock tick
    ticks = np.rint(rows[:, 0] * CLOCK_HZ).astype(int)
    assert vcd.endtime == meta["window_end_tick"] == ticks[-1] + 1
    edges_checked = 0
    for name in (h for h in header if h.startswith("g")):
        channel, gate = name[1:].split("_", 1)
        changes = [(t, v) for t, v in vcd[f"pwm.{channel}.{gate}"].tv if v != "x"]
        column = rows[:, header.index(name)].astype(int)
        at = np.flatnonzero(np.diff(column)) + 1  # rows where the gate changes
        expected = [(int(ticks[0]), str(column[0]))]
        expected += [(int(ticks[i]), str(column[i])) for i in at]
        assert changes == expected, name
        edges_checked += len(at)
    assert edges_checked >= 16 * 4  # each gate switches at least twice a period


def test_vcd_date_is_the_capture_date(capture) -> None:
    meta = json.loads((capture / "waveforms.json").read_text())
    text = (capture / "gates.vcd").read_text()
    date = text.split("$date", 1)[1].split("$end", 1)[0].strip()
    assert date == meta["date"]
