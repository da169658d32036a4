"""Shared pieces of the grid tests: a tiny grid whose points are cheap (ideal drive)."""

from __future__ import annotations

import pytest

from usmdrive import params
from usmdrive.grid import GridSpec, build
from usmdrive.modes import Mode
from usmdrive.sweep import DriveKind


@pytest.fixture(scope="session")
def published():
    return params.load()


@pytest.fixture
def tiny(published) -> GridSpec:
    """2 preloads x 2 frequencies x 2 torques = 8 points of the stator alone."""
    return build(published, Mode.STAT, drive=DriveKind.IDEAL,
                 settings={"freq": "47400,47600", "torque": "0,0.2"},
                 param_axes=["contact.preload_n=140,160"])
