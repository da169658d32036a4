"""The calibration tool: its targets, and the shipped set as one of its fits."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from usmdrive import params

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import calibrate

#: the targets the shipped set misses: the differential no-load speed, which one set
#: cannot hold together with the dual curve's loaded end (docs/plant.md)
KNOWN_MISSES = {"differential no load"}


def test_the_shipped_set_meets_every_target_of_the_fit_but_the_known_misses() -> None:
    found = calibrate.targets(params.load())
    # 5 single speeds + stall, twice; 5 dual speeds + stall; the differential drive's
    # no-load speed, its five "slower than either single mode" and "turning at 0.4 N*m"
    assert len(found) == 25
    missed = {name for name, m, b in found if abs(m) > b}
    # every published target holds; a refit that meets a known miss must say so here
    assert missed == KNOWN_MISSES, sorted(missed)


def test_the_differential_targets_bite() -> None:
    p = params.load()
    by_name = {name: m for name, m, _ in calibrate.targets(p)}
    # the shipped set: slower than either single mode, so the one-sided misfits are 0
    assert all(by_name[f"differential slower {t:.1f} N*m"] == 0.0 for t in calibrate.TORQUES)
    # a rotor with a fifth of its drive hardly brakes the stator's wave: the differential
    # drive runs nearly as fast as the stator alone, well above the rotor alone
    weak = calibrate._with(p, {"plant.rotor.force_factor_n_per_v":
                               0.2 * p.plant.rotor.force_factor_n_per_v})
    weak_by_name = {name: (m, b) for name, m, b in calibrate.targets(weak)}
    misfit, band = weak_by_name["differential slower 0.0 N*m"]
    assert misfit > band


def test_write_rewrites_only_the_fitted_values(tmp_path: Path) -> None:
    from importlib import resources

    text = resources.files("usmdrive.data").joinpath(params.PUBLISHED).read_text("utf-8")
    target = tmp_path / "set.toml"
    target.write_text(text, encoding="utf-8")
    p = calibrate._with(params.load(), {"plant.contact.friction_coefficient": 0.125})
    calibrate.write(p, target)
    changed = [(a, b) for a, b in zip(text.splitlines(), target.read_text().splitlines(),
                                      strict=True) if a != b]
    assert changed and all(b.startswith("friction_coefficient = ") for _, b in changed)
    assert params.load(target).plant.contact.friction_coefficient == 0.125


@pytest.mark.slow
def test_a_fit_from_the_shipped_set_lands_on_the_shipped_set() -> None:
    p = params.load()
    assert calibrate.fit(p) is p
