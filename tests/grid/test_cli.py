"""``usmdrive sweep grid`` on the command line: one-line errors with exit 2, files, plots."""

from __future__ import annotations

import pytest

from usmdrive import cli
from usmdrive.grid import read_rows

TINY = ["sweep", "grid", "--mode", "STAT", "--drive", "ideal", "--freq", "47400,47600",
        "--torque", "0,0.2", "--quiet"]


def _error(capsys, argv: list[str]) -> str:
    assert cli.main(argv) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("usmdrive: error: ")
    return err


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ([], "--out FILE.csv is required"),
        (["--out", "x.txt"], "must end in .csv"),
        (["--out", "nodir/x.csv"], "no directory"),
        (["--out", "g.csv", "--executor", "dask"], "needs --scheduler"),
        (["--out", "g.csv", "--executor", "inproc", "--workers", "2"], "only for --executor pool"),
        (["--out", "g.csv", "--param", "contact.preload_n=-5"], "must be > 0.0 N"),
        (["--out", "g.csv", "--preload", "1:5:0"], "step 0 does not lead"),
        (["--out", "g.csv", "--param", "stator.foo=1"], "unknown parameter"),
        (["--out", "g.csv", "--format", "json"], "writes CSV"),
        (["--out", "g.csv", "--plot", "g.svg"], "must end in .png"),
    ],
)
def test_bad_grid_arguments_exit_2_with_one_line(tmp_path, monkeypatch, capsys, extra,
                                                 message) -> None:
    monkeypatch.chdir(tmp_path)
    assert message in _error(capsys, TINY + extra)
    assert not (tmp_path / "g.csv").exists()


def test_grid_options_are_refused_outside_a_grid(capsys) -> None:
    err = _error(capsys, ["sweep", "load", "--torque", "0", "--out", "x.csv"])
    assert "--out: only for 'sweep grid'" in err


def test_an_existing_file_needs_resume_or_force(tmp_path, capsys) -> None:
    out = tmp_path / "g.csv"
    assert cli.main([*TINY, "--out", str(out)]) == 0
    first = out.read_text()
    assert len(read_rows(out)) == 4
    assert "--resume to continue it" in _error(capsys, [*TINY, "--out", str(out)])
    assert cli.main([*TINY, "--out", str(out), "--resume"]) == 0  # nothing left to do
    assert out.read_text() == first
    assert cli.main([*TINY, "--out", str(out), "--force"]) == 0
    assert sorted(out.read_text().splitlines()) == sorted(first.splitlines())
    other = ["sweep", "grid", "--mode", "STAT", "--drive", "ideal", "--freq", "47500",
             "--out", str(out), "--resume", "--quiet"]
    assert "another grid" in _error(capsys, other)


def test_a_grid_plot_has_labelled_axes(tmp_path) -> None:
    from usmdrive.grid import build
    from usmdrive.report.sweep_plot import grid_figure

    out = tmp_path / "g.csv"
    png = tmp_path / "g.png"
    assert cli.main([*TINY, "--out", str(out), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from usmdrive import params
    from usmdrive.modes import Mode
    from usmdrive.sweep import DriveKind

    spec = build(params.load(), Mode.STAT, drive=DriveKind.IDEAL,
                 settings={"freq": "47400,47600", "torque": "0,0.2"})
    (ax,) = grid_figure(spec, read_rows(out)).axes
    assert ax.get_xlabel() == "load torque (N·m)"
    assert ax.get_ylabel() == "rotor speed (rpm)"
    labels = [line.get_label() for line in ax.get_lines()]
    assert labels == ["freq_hz=47400", "freq_hz=47600"]
    assert list(ax.get_lines()[0].get_xdata()) == [0.0, 0.2]


def test_a_one_axis_grid_plot_is_one_emulator_line(tmp_path) -> None:
    out = tmp_path / "g.csv"
    png = tmp_path / "g.png"
    argv = ["sweep", "grid", "--mode", "ROT", "--drive", "ideal", "--freq", "47900,48000,48100",
            "--out", str(out), "--plot", str(png), "--quiet"]
    assert cli.main(argv) == 0
    assert png.read_bytes()[:4] == b"\x89PNG"
    rows = sorted(read_rows(out), key=lambda r: r["index"])
    assert [r["freq_hz"] for r in rows] == [47900.0, 48000.0, 48100.0]
    assert rows[1]["speed_rpm"] > rows[0]["speed_rpm"]  # 48 kHz is the rotor's best


def test_progress_bars_only_on_a_terminal(monkeypatch) -> None:
    import sys

    from usmdrive.grid.progress import progress_bar

    monkeypatch.setattr(sys.stderr, "isatty", lambda: False, raising=False)
    assert progress_bar(10, "x").disable
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True, raising=False)
    bar = progress_bar(10, "x")
    assert not bar.disable
    bar.close()
    assert progress_bar(10, "x", quiet=True).disable


def test_a_three_axis_grid_plot_has_a_panel_per_value_of_the_first_axis(published) -> None:
    from usmdrive.grid import build
    from usmdrive.modes import Mode
    from usmdrive.report.sweep_plot import grid_figure

    spec = build(published, Mode.DUAL, settings={"freq": "47000,47500", "torque": "0:0.4:0.1"},
                 param_axes=["contact.preload_n=140,150,160"])
    rows = [{"index": t.index, "plant.contact.preload_n": t.coords[0], "freq_hz": t.coords[1],
             "torque_nm": t.coords[2], "speed_rpm": 40.0 - 20.0 * t.coords[2]}
            for t in spec.tasks()]
    fig = grid_figure(spec, rows)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert [ax.get_title() for ax in visible] == [
        "preload_n=140", "preload_n=150", "preload_n=160"]
    assert all(ax.get_xlabel() == "load torque (N·m)" for ax in visible)
    assert visible[0].get_ylabel() == "rotor speed (rpm)"
    for ax in visible:
        labels = [ln.get_label() for ln in ax.get_lines()]
        published_here = [lab for lab in labels if lab.startswith("Dong & Xu")]
        # the paper's dual curve is the 150 N panel's 47.5 kHz line
        assert published_here == (["Dong & Xu 2023 (dual) at 47500 Hz, 150 N"]
                                  if ax.get_title() == "preload_n=150" else [])
        assert labels[:2] == ["freq_hz=47000", "freq_hz=47500"]
