"""A report on tiny grids with the ideal drive, written once for the module's tests."""

from __future__ import annotations

import pytest

from usmdrive import params
from usmdrive.modes import Mode
from usmdrive.report.build import write_report
from usmdrive.report.experiments import Plan
from usmdrive.sweep import DriveKind

#: 500 Hz frequency steps, 0.2 N*m load-curve steps: every experiment, few points
TINY = Plan(DriveKind.IDEAL, "48500:46500:-500", "49000:47000:-500",
            {m: "0:0.8:0.2" for m in Mode})


@pytest.fixture(scope="session")
def published():
    return params.load()


@pytest.fixture(scope="session")
def report_dir(tmp_path_factory, published):
    directory = tmp_path_factory.mktemp("report")
    report = write_report(directory, published, TINY)
    return directory, report
