"""``usmdrive report``: figures with labelled axes, tables that are the sweeps' numbers."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
from matplotlib.image import imread
from numpy.testing import assert_allclose

from usmdrive import cli
from usmdrive.modes import Mode
from usmdrive.plant.published import DUAL, NO_LOAD_SPEED, ROTOR, STALL_TORQUE, STATOR

FIGURES = {
    "speed_vs_frequency_stator.png": [("drive frequency (Hz)", "rotor speed (rpm)")],
    "speed_vs_frequency_rotor.png": [("drive frequency (Hz)", "rotor speed (rpm)")],
    "load_curve_stat.png": [("load torque (N·m)", "rotor speed (rpm)")],
    "load_curve_rot.png": [("load torque (N·m)", "rotor speed (rpm)")],
    "load_curve_dual.png": [("load torque (N·m)", "rotor speed (rpm)")],
    "load_curve_diff.png": [("load torque (N·m)", "rotor speed (rpm)")],
    "load_curves.png": [("load torque (N·m)", "rotor speed (rpm)")],
    "power_vs_torque.png": [("load torque (N·m)", "output power (W)"),
                            ("load torque (N·m)", "efficiency, output / piezo electrical "
                                                  "power (%)")],
    "startup.png": [("time (ms)", "vibration amplitude (µm)"), ("time (ms)", "rotor speed (rpm)")],
    "differential_speed_ripple.png": [("load torque (N·m)", "rotor speed (rpm)"),
                                      ("load torque (N·m)", "speed ripple, peak to peak (%)")],
    # four panels three a row: the lowest of each column has the x label, the first of each
    # row the y label; the last two places stay empty
    "contact_models_load.png": [("", "rotor speed (rpm)"), ("load torque (N·m)", ""),
                                ("load torque (N·m)", ""),
                                ("load torque (N·m)", "rotor speed (rpm)"), ("", ""), ("", "")],
    "contact_models_startup.png": [("time (ms)", "vibration amplitude (µm)"),
                                   ("time (ms)", "rotor speed (rpm)")],
}


def _rows(directory) -> list[dict]:
    return json.loads((directory / "report.json").read_text())["rows"]


def test_every_figure_is_a_png_with_labelled_axes(report_dir) -> None:
    directory, report = report_dir
    assert set(report.figures) == set(FIGURES)
    for name, labels in FIGURES.items():
        data = (directory / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n", name
        image = imread(directory / name)
        assert image.ndim == 3 and image.shape[0] > 300 and image.shape[1] > 500
        assert image.std() > 0.05, f"{name} looks blank"
        axes = report.figures[name].axes
        assert [(ax.get_xlabel(), ax.get_ylabel()) for ax in axes] == labels, name


def test_figures_are_linked_from_the_page(report_dir) -> None:
    directory, _ = report_dir
    page = (directory / "report.md").read_text()
    for name in FIGURES:
        assert f"]({name})" in page


def test_published_points_are_drawn_over_the_load_curves(report_dir) -> None:
    _, report = report_dir
    for name, speeds in (("load_curve_stat.png", STATOR), ("load_curve_rot.png", ROTOR),
                         ("load_curve_dual.png", DUAL)):
        (ax,) = report.figures[name].axes
        published = [ln for ln in ax.get_lines() if ln.get_label().startswith("Dong & Xu")]
        assert len(published) == 1
        assert list(published[0].get_ydata()) == list(speeds)
    (ax,) = report.figures["load_curve_diff.png"].axes  # no published DIFF curve
    assert not [ln for ln in ax.get_lines() if ln.get_label().startswith("Dong & Xu")]


@pytest.mark.parametrize(("mode", "freq", "group"), [
    ("STAT", "47500", "Speed against load, stator alone (47.5 kHz)"),
    ("ROT", "48000", "Speed against load, rotor alone (48 kHz)"),
    ("DUAL", "47500", "Speed against load, dual (47.5 kHz)"),
])
def test_load_table_values_are_what_the_sweep_gives(report_dir, capsys, mode, freq,
                                                    group) -> None:
    directory, _ = report_dir
    argv = ["sweep", "load", "--mode", mode, "--freq", freq, "--torque", "0:0.4:0.1",
            "--drive", "ideal", "--format", "json"]
    assert cli.main(argv) == 0
    sweep = [r["speed_rpm"] for r in json.loads(capsys.readouterr().out)["rows"]]
    rows = [r for r in _rows(directory) if r["group"] == group]
    assert [r["emulator"] for r in rows] == sweep  # the same numbers, bit for bit
    assert rows[0]["command"] == "usmdrive sweep load --mode " + " ".join(argv[3:-2])
    page = (directory / "report.md").read_text()
    for r in rows:
        line = next(ln for ln in page.splitlines()
                    if ln.startswith(f"| {r['quantity']} |") and f"| {r['emulator']:.2f} |" in ln)
        assert f"| {r['published']:.2f} |" in line


def test_differences_are_emulator_minus_published(report_dir) -> None:
    directory, _ = report_dir
    checked = 0
    for r in _rows(directory):
        if r["published"] is None:
            assert r["difference"] is None
            continue
        assert r["difference"] == pytest.approx(r["emulator"] - r["published"], abs=1e-12)
        assert r["difference_pct"] == pytest.approx(
            100 * (r["emulator"] - r["published"]) / abs(r["published"]), rel=1e-12)
        checked += 1
    assert checked >= 30


def test_operating_point_rows_carry_the_published_values(report_dir) -> None:
    directory, _ = report_dir
    by_name = {r["quantity"]: r for r in _rows(directory)}
    assert by_name["max speed, stator alone"]["published"] == NO_LOAD_SPEED["stator"]
    assert by_name["best frequency, rotor alone"]["published"] == 48000.0
    assert by_name["max torque (stall), dual"]["published"] == STALL_TORQUE["dual"]
    assert by_name["max torque (stall), differential"]["published"] is None
    assert by_name["dual over stator alone: no-load speed"]["published"] == pytest.approx(
        100 * (48.1 / 30.2 - 1))


def test_startup_follows_the_envelope_with_the_contact_lifted(report_dir, published) -> None:
    _, report = report_dir
    run = report.startup
    tau = published.plant.stator.envelope_time_constant_s
    assert_allclose(run.tau_s, tau)
    # τ = 2m/c = Q/(π f_r), motor.md
    assert_allclose(tau, published.plant.stator.quality_factor / (np.pi * 47500.0), rtol=1e-12)
    t = np.asarray(run.t_amp_s)
    envelope = run.free_final_m * (1 - np.exp(-t / tau))
    assert_allclose(run.free_amplitude_m, envelope, rtol=0, atol=1e-4 * run.free_final_m)
    tau_row = next(r for r in report.rows if r.quantity.startswith("envelope time constant"))
    assert_allclose(tau_row.emulator, 1e3 * tau, rtol=1e-3)
    # pressed on, the contact's damping slows the build-up and the rotor starts
    assert run.amplitude_m[int(tau / 2e-5)] < 0.95 * envelope[int(tau / 2e-5)]
    assert run.speed_rpm[0] >= 0.0 and run.speed_rpm[-1] > 25.0


def test_the_report_refuses_a_non_empty_directory(tmp_path, capsys) -> None:
    (tmp_path / "old.txt").write_text("x")
    assert cli.main(["report", str(tmp_path), "--quick"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "not empty (--force" in err
    assert cli.main(["report", str(tmp_path / "old.txt")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert cli.main(["report", str(tmp_path / "a" / "b")]) == 2
    assert re.search(r"no directory .* to create it in", capsys.readouterr().err)
    assert [p.name for p in tmp_path.iterdir()] == ["old.txt"]


def test_the_command_writes_the_report_with_force(tmp_path, capsys) -> None:
    (tmp_path / "old.txt").write_text("x")
    assert cli.main(["report", str(tmp_path), "--quick", "--drive", "ideal", "--force"]) == 0
    err = capsys.readouterr().err
    assert err == f"usmdrive: report in {tmp_path / 'report.md'}\n"  # no bar: not a tty
    assert (tmp_path / "report.md").read_text().startswith("# Dong & Xu 2023 on the emulator")
    assert len(list(tmp_path.glob("*.png"))) == len(FIGURES)


def test_no_published_values_beside_another_preload(tmp_path, published) -> None:
    import dataclasses

    from usmdrive.report.build import write_report

    from .conftest import TINY

    contact = dataclasses.replace(published.plant.contact, preload_n=120.0)
    p = dataclasses.replace(published, plant=dataclasses.replace(published.plant,
                                                                 contact=contact))
    report = write_report(tmp_path, p, TINY, params_label="preload 120 N")
    assert all(r.published is None for r in report.rows
               if not r.quantity.startswith("envelope time constant"))
    assert "not the paper's 150 N: no published values" in (tmp_path / "report.md").read_text()
    (ax,) = report.figures["load_curve_stat.png"].axes
    assert [ln.get_label() for ln in ax.get_lines()] == ["emulator"]


def test_the_page_opens_with_the_papers_claims(report_dir) -> None:
    directory, report = report_dir
    page = (directory / "report.md").read_text()
    headings = re.findall(r"^## (.*)$", page, flags=re.M)
    assert headings[0] == "The paper's claims"
    # before the introduction
    assert page.index("## The paper's claims") < page.index("The experiments of Dong & Xu")
    claims = {r.quantity: r for r in report.rows if r.group == "The paper's claims"}
    gain = claims["dual over stator alone: no-load speed"]
    assert gain.published == pytest.approx(100 * (48.1 / 30.2 - 1))
    stat0 = report.sweeps[("table", Mode.STAT)].speeds[0]
    dual0 = report.sweeps[("table", Mode.DUAL)].speeds[0]
    assert gain.emulator == pytest.approx(100 * (dual0 / stat0 - 1))
    total = claims["dual over the sum of the single modes: no load"]
    assert total.published == pytest.approx(100 * (48.1 / 50.3 - 1))
    rot0 = report.sweeps[("table", Mode.ROT)].speeds[0]
    assert total.emulator == pytest.approx(100 * (dual0 / (stat0 + rot0) - 1))
    slower = next(r for q, r in claims.items() if q.startswith("differential over the slower"))
    diff = report.sweeps[("table", Mode.DIFF)].speeds
    singles = [min(s, r) for s, r in zip(report.sweeps[("table", Mode.STAT)].speeds,
                                        report.sweeps[("table", Mode.ROT)].speeds, strict=True)]
    assert slower.emulator == pytest.approx(max(100 * d / s for d, s in zip(diff, singles,
                                                                            strict=True)))


def test_the_differential_ripple_is_the_sweeps(report_dir) -> None:
    _, report = report_dir
    rows = [r for r in report.rows if r.group.startswith("Differential drive")]
    points = report.sweeps[("table", Mode.DIFF)].points
    assert [r.emulator for r in rows] == [pt.ripple_pct for pt in points]
    assert all(r.published is None for r in rows)
    assert rows[0].emulator > 1.0  # counter-running waves ripple; a single wave below 0.1 %
    (_, ripple) = report.figures["differential_speed_ripple.png"].axes
    (line,) = ripple.get_lines()
    curve = report.sweeps[("curve", Mode.DIFF)]
    assert list(line.get_ydata()) == [pt.ripple_pct for pt in curve.points]


def test_both_contact_models_run_the_same_sweeps_against_the_paper(report_dir) -> None:
    _, report = report_dir
    assert set(report.point_sweeps) == {k for k in report.sweeps if k[0] != "freq"}
    rows = {r.quantity: r for r in report.rows if r.group.startswith("Point contact")}
    point_stat = report.point_sweeps[("table", Mode.STAT)].speeds
    assert rows["stator alone: speed at 0.0 N·m"].emulator == point_stat[0]
    assert rows["stator alone: speed at 0.0 N·m"].published == STATOR[0]
    assert "--params" in report.point_sweeps[("table", Mode.STAT)].command
    # the two models differ (each its own fit), and both start the rotor
    assert point_stat != report.sweeps[("table", Mode.STAT)].speeds
    assert report.point_startup.speed_rpm[-1] > 10.0
    for ax in report.figures["contact_models_load.png"].axes[:4]:
        labels = [ln.get_label() for ln in ax.get_lines()]
        assert "distributed contact (Dong & Xu)" in labels
        assert "point contact (Mashimo & Terashima)" in labels
