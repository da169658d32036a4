"""``usmdrive scope``: files written, header, bad arguments."""

import json

import numpy as np
import pytest

from usmdrive import cli


@pytest.fixture
def scope_cli(monkeypatch):
    # the scope subcommand is registered here until cli.COMMANDS lists it
    monkeypatch.setitem(cli.COMMANDS, "scope", "usmdrive.commands.scope_cmd")
    return cli.main


def test_scope_writes_waveforms_and_gates(scope_cli, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    rc = scope_cli(["scope", "--mode", "DUAL", "--freq", "47500", "--phase", "30",
                    "--volt", "300", "--torque", "0.2", "--settle", "0.02",
                    "--window", "4.2e-5", "--stride", "5", "--out", str(out)])
    assert rc == 0
    meta = json.loads((out / "waveforms.json").read_text())
    assert meta["torque_nm"] == 0.2 and meta["load"] == "motor attached"
    assert meta["frequency_produced_hz"] == pytest.approx(47505.938242, abs=1e-6)
    lines = (out / "waveforms.csv").read_text().splitlines()
    columns = lines[0].split(",")
    assert columns[:5] == ["t_s", "vA_v", "vB_v", "vAp_v", "vBp_v"]
    assert {"vbrA_v", "iA_a", "ibusA_a", "gA_a_hi", "gBp_b_lo"} <= set(columns)
    table = np.loadtxt(lines[1:], delimiter=",")
    assert table.shape[1] == len(columns)
    assert np.all(np.diff(table[:, 0]) > 0)
    # two periods at 300 Vpp: the piezo voltages swing to about +-150 V
    for c in range(1, 5):
        assert 140.0 < table[:, c].max() < 160.0
        assert -160.0 < table[:, c].min() < -140.0
    vcd = (out / "gates.vcd").read_text()
    assert "$timescale 10 ns $end" in vcd and "a_hi" in vcd
    assert "wrote" in capsys.readouterr().err


def test_scope_with_the_bare_bvd_load(scope_cli, tmp_path) -> None:
    out = tmp_path / "lin"
    rc = scope_cli(["scope", "--mode", "STAT", "--torque", "0.2", "--settle", "0.005",
                    "--window", "4.2e-5", "--linear-load", "--out", str(out)])
    assert rc == 0
    meta = json.loads((out / "waveforms.json").read_text())
    assert "no effect" in meta["load"]


@pytest.mark.parametrize(
    "bad",
    [["--mode", "TURBO"], ["--freq", "1000"], ["--volt", "400"], ["--phase", "200"],
     ["--window", "0"], ["--torque", "-1"], ["--dir", "UP"], ["--freq", "nan"],
     ["--window", "0.02", "--stride", "1"]],
)
def test_bad_arguments_exit_2_with_one_line(scope_cli, tmp_path, capsys, bad) -> None:
    rc = scope_cli(["scope", "--out", str(tmp_path / "x"), *bad])
    assert rc == 2
    err = capsys.readouterr().err
    assert err.startswith("usmdrive: error: ") and err.count("\n") == 1


SHORT = ["scope", "--mode", "STAT", "--settle", "0.001", "--window", "2e-5", "--linear-load"]


def test_an_earlier_capture_is_kept_unless_force(scope_cli, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert scope_cli([*SHORT, "--out", str(out)]) == 0
    first = {f.name: f.read_bytes() for f in out.iterdir()}
    assert set(first) == {"waveforms.csv", "waveforms.json", "gates.vcd"}
    capsys.readouterr()
    assert scope_cli([*SHORT, "--phase", "90", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "not empty (--force to write into it)" in err and err.count("\n") == 1
    assert {f.name: f.read_bytes() for f in out.iterdir()} == first
    assert scope_cli([*SHORT, "--phase", "90", "--out", str(out), "--force"]) == 0
    assert json.loads((out / "waveforms.json").read_text())["phase_deg"] == 90.0


def test_a_refused_recording_creates_no_directory(scope_cli, tmp_path) -> None:
    out = tmp_path / "x"
    assert scope_cli(["scope", "--window", "0.02", "--stride", "1", "--out", str(out)]) == 2
    assert not out.exists()


def test_the_default_stride_fits_a_long_window(scope_cli, tmp_path, monkeypatch) -> None:
    from usmdrive.commands import scope_cmd
    from usmdrive.power import scope

    # the documented 0.02 s at 500 000 samples, scaled down: 1e-4 s at 2500 samples
    monkeypatch.setattr(scope, "MAX_SAMPLES", 2500)
    monkeypatch.setattr(scope_cmd, "MAX_SAMPLES", 2500)
    out = tmp_path / "long"
    assert scope_cli(["scope", "--mode", "STAT", "--settle", "0.001", "--window", "1e-4",
                      "--linear-load", "--out", str(out)]) == 0
    meta = json.loads((out / "waveforms.json").read_text())
    stride = meta["stride_ticks"]
    rows = len((out / "waveforms.csv").read_text().splitlines()) - 1
    span = meta["window_end_tick"] - meta["window_start_tick"]
    # the window is whole periods (5 of 2105 ticks): the fewest ticks that fit 2500 rows
    assert span == 5 * 2105 and stride == 5
    assert rows <= 2500 < span / (stride - 1)
    assert abs(rows - span / stride) <= 1


@pytest.mark.slow
def test_the_documented_longest_window_records(scope_cli, tmp_path) -> None:
    out = tmp_path / "max"
    assert scope_cli(["scope", "--window", "0.02", "--out", str(out)]) == 0
    meta = json.loads((out / "waveforms.json").read_text())
    assert meta["stride_ticks"] == 5  # 951 whole periods of 2105 ticks in 500 000 rows
    assert meta["window_end_s"] - meta["window_start_s"] >= 0.02
    assert len((out / "waveforms.csv").read_text().splitlines()) - 1 <= 500_000
