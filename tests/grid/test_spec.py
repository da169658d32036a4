"""Grid axes: parsing, validation against the parameter schema, point order."""

from __future__ import annotations

import pytest

from usmdrive.errors import UsageError
from usmdrive.grid import build, parse_param
from usmdrive.modes import Mode
from usmdrive.plant import Motor
from usmdrive.plant.phasing import best_phase_deg
from usmdrive.sweep import DriveKind


def test_short_and_full_parameter_names_are_the_same_axis() -> None:
    short = parse_param("contact.preload_n=120:180:30")
    full = parse_param("plant.contact.preload_n=120:180:30")
    assert short == full
    assert short.name == "plant.contact.preload_n"
    assert short.values == (120.0, 150.0, 180.0)


def test_integer_parameters_get_integer_values() -> None:
    axis = parse_param("contact.wave_number=8,9")
    assert axis.values == (8, 9)
    assert all(type(v) is int for v in axis.values)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("contact.preload_n", "expected SECTION.NAME=RANGE"),
        ("contact.nonsense=1", "unknown parameter 'plant.contact.nonsense'"),
        ("gearbox.ratio=1", "unknown parameter 'plant.gearbox'"),
        ("contact=1", "is a section, not a parameter"),
        ("contact.wave_number=8.5", "takes whole numbers"),
        ("contact.model=1", "is a choice (distributed, point)"),
        ("contact.preload_n=1:2:-1", "does not lead from"),
        ("contact.preload_n=abc", "expected start:stop:step"),
        ("9x.y=1", "not a dotted parameter name"),
    ],
)
def test_bad_parameter_axes_are_refused(text: str, message: str) -> None:
    with pytest.raises(UsageError, match=message.replace("(", r"\(").replace(")", r"\)")):
        parse_param(text)


@pytest.mark.parametrize(
    ("axis", "message"),
    [
        # the schema's range: preload > 0
        ("contact.preload_n=0,100", r"plant\.contact\.preload_n: must be > 0\.0 N, got 0\.0"),
        ("stator.quality_factor=0.5", r"must be >= 1\.0 1, got 0\.5"),
        # a cross-field check of PlantParams.validate (n h0 below the contact radius)
        ("stator.half_thickness_m=0.004", "n\\*h0 must be below the contact radius"),
    ],
)
def test_values_are_validated_by_the_parameter_schema(published, axis: str, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        build(published, Mode.STAT, param_axes=[axis])


def test_cross_field_checks_see_combinations(published) -> None:
    # each value alone is admissible, the pair is not (breakaway >= bearing friction)
    with pytest.raises(UsageError, match="breakaway_friction_n_m: must be at least"):
        build(published, Mode.STAT, param_axes=["mechanics.bearing_friction_n_m=0.002,0.05",
                                                "mechanics.breakaway_friction_n_m=0.02,0.06"])


def test_settings_are_checked_against_their_limits(published) -> None:
    with pytest.raises(UsageError, match=r"--freq: 70000 Hz is outside 40000\.\.60000"):
        build(published, Mode.STAT, settings={"freq": "47000,70000"})
    with pytest.raises(UsageError, match=r"--torque: -0\.1 N\*m is outside"):
        build(published, Mode.STAT, settings={"torque": "-0.1"})


def test_a_grid_needs_an_axis_and_no_repeats(published) -> None:
    with pytest.raises(UsageError, match="at least one axis"):
        build(published, Mode.STAT)
    with pytest.raises(UsageError, match="given twice"):
        build(published, Mode.STAT, param_axes=["contact.preload_n=1", "plant.contact.preload_n=2"])


def test_power_parameters_are_refused_with_the_ideal_drive(published) -> None:
    with pytest.raises(UsageError, match="no effect with --drive ideal"):
        build(published, Mode.STAT, drive=DriveKind.IDEAL,
              param_axes=["power.network.turns_ratio=4,5"])
    spec = build(published, Mode.STAT, param_axes=["power.network.turns_ratio=4,5"])
    assert [t.params.power.network.turns_ratio for t in spec.tasks()] == [4.0, 5.0]


def test_points_are_row_major_with_the_last_axis_fastest(tiny) -> None:
    tasks = list(tiny.tasks())
    assert tiny.size == 8 == len(tasks)
    assert tiny.columns == ("index", "plant.contact.preload_n", "freq_hz", "torque_nm")
    assert [t.index for t in tasks] == list(range(8))
    assert tasks[0].coords == (140.0, 47400.0, 0.0)
    assert tasks[1].coords == (140.0, 47400.0, 0.2)
    assert tasks[2].coords == (140.0, 47600.0, 0.0)
    assert tasks[4].coords == (160.0, 47400.0, 0.0)
    for t in tasks:
        assert t.params.plant.contact.preload_n == t.coords[0]
        assert (t.settings.freq_hz, t.settings.torque_nm) == t.coords[1:]
        assert t.settings.vpp == 300.0 and t.settings.phase_deg == 0.0
    assert [t.index for t in tiny.tasks(skip=frozenset({0, 5, 7}))] == [1, 2, 3, 4, 6]


def test_dual_points_get_the_best_phase_of_their_own_motor(published) -> None:
    spec = build(published, Mode.DUAL, settings={"freq": "47000,48000"},
                 param_axes=["contact.crest_offset_deg=0,30"])
    for t in spec.tasks():
        expected = best_phase_deg(Motor(t.params.plant), t.settings.freq_hz)
        assert t.settings.phase_deg == expected
    phases = {t.settings.phase_deg for t in spec.tasks()}
    assert len(phases) == 4  # frequency and crest offset both move it


def test_meta_names_everything_that_identifies_the_grid(tiny, published) -> None:
    meta = tiny.meta()
    assert meta["mode"] == "STAT" and meta["drive"] == "ideal"
    assert meta["axes"][0] == ["plant.contact.preload_n", [140.0, 160.0]]
    assert meta["fixed"] == {"phase_deg": None, "vpp": 300.0}
    other = build(published, Mode.STAT, drive=DriveKind.IDEAL,
                  settings={"freq": "47400,47600", "torque": "0,0.25"},
                  param_axes=["contact.preload_n=140,160"])
    assert other.meta() != meta
