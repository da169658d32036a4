"""The calibration tool: its targets, and the shipped set as one of its fits."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

from usmdrive import params

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
import calibrate


def test_the_shipped_set_meets_every_target_of_the_fit_on_the_steady_curves() -> None:
    p = params.load()
    scaled = calibrate.residuals(p, "all", differential=True) / calibrate.bands("all", True)
    # 5 single speeds + stall, twice; 5 dual speeds + stall; the differential target
    assert scaled.size == 19
    assert np.all(np.abs(scaled) <= 1.0), np.round(scaled, 2)


def test_the_differential_target_is_one_sided() -> None:
    p = params.load()
    # the shipped set: slower than the rotor alone (ratio < 1)
    assert calibrate.differential_excess(p) < 1.0 - calibrate.DIFF_RATIO
    # a stator driven much harder outruns the rotor's counter-wave: the target bites
    strong = calibrate._with(p, {"plant.stator.force_factor_n_per_v": 2.0})
    assert calibrate.differential_excess(strong) > 0.5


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
def test_a_fit_from_the_shipped_set_stays_within_every_band() -> None:
    p = calibrate.fit(params.load(), dual="all", differential=True)
    scaled = calibrate.residuals(p, "all", differential=True) / calibrate.bands("all", True)
    assert np.all(np.abs(scaled) <= 1.0), np.round(scaled, 2)
