"""The ``usm_scenario`` marker's arguments, through a pytest run of a user's test file.

A subprocess pytest runs the file as a user's suite would (the plugin is loaded from
its entry point); its report is read back.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from usmdrive.testing import plugin

SCENARIO = """\
[start]
resonance_offset_hz = 0.0

[[load]]
t = 0.0
torque_nm = 0.3
"""

USER_TESTS = """\
import pytest


def _loaded(drive):
    drive.set_output(True)
    drive.step(0.5)
    return drive.measure_torque()


@pytest.mark.usm_scenario("scenarios/brake.toml")
def test_positional_file(usm_drive):
    assert _loaded(usm_drive) == pytest.approx(0.3)


@pytest.mark.usm_scenario(file="scenarios/brake.toml")
def test_file_keyword(usm_drive):
    assert _loaded(usm_drive) == pytest.approx(0.3)


@pytest.mark.usm_scenario(lod=[(0.0, 0.1)])
def test_unknown_keyword(usm_drive):
    pass


@pytest.mark.usm_scenario("scenarios/brake.toml", "other.toml")
def test_two_positional(usm_drive):
    pass


@pytest.mark.usm_scenario(42)
def test_positional_not_a_path(usm_drive):
    pass


@pytest.mark.usm_scenario("scenarios/brake.toml", load=[(0.0, 0.1)])
def test_file_and_inline(usm_drive):
    pass


@pytest.mark.usm_scenario("scenarios/brake.toml", file="scenarios/brake.toml")
def test_file_twice(usm_drive):
    pass


@pytest.mark.usm_scenario("scenarios/missing.toml")
def test_missing_file(usm_drive):
    pass
"""


def _pytest(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            "-rA",
            "-o",
            "addopts=",
            *args,
        ],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=240,
        stdin=subprocess.DEVNULL,
        env={**os.environ, "COLUMNS": "400"},
    )  # the summary lines are cut to the width


def test_marker_takes_a_toml_file_and_refuses_what_it_does_not_know(tmp_path: Path) -> None:
    (tmp_path / "scenarios").mkdir()
    (tmp_path / "scenarios" / "brake.toml").write_text(SCENARIO)
    (tmp_path / "test_user.py").write_text(USER_TESTS)
    done = _pytest(tmp_path, "test_user.py")
    report = done.stdout
    # the scenario file's 0.3 N*m brake reached the emulator, both ways of naming it
    assert "PASSED test_user.py::test_positional_file" in report, report
    assert "PASSED test_user.py::test_file_keyword" in report, report
    refusals = {
        "test_unknown_keyword": "unknown keyword argument 'lod'",
        "test_two_positional": "at most one positional argument",
        "test_positional_not_a_path": "scenario file path, got 42",
        "test_file_and_inline": "give a scenario file or inline load, not both",
        "test_file_twice": "the scenario file is given twice",
        "test_missing_file": "missing.toml",
    }
    for test, message in refusals.items():
        assert f"ERROR test_user.py::{test} - pytest.UsageError: usm_scenario:" in report, test
        assert message in report, (test, report)
    assert "2 passed, 6 errors" in report, report
    assert done.returncode == 1


def _serve(clock: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", clock],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )


def test_fixture_takes_a_virtual_drive_and_refuses_one_on_the_real_clock() -> None:
    # what usm_drive does with the drive it is given (--usm-port): check SYST:CLOC?
    real, virtual = _serve("real"), _serve("virtual")
    try:
        assert real.stdout is not None and virtual.stdout is not None
        real_port, virtual_port = real.stdout.readline().strip(), virtual.stdout.readline().strip()
        with pytest.raises(pytest.UsageError) as info:
            plugin._virtual_client(real_port)
        with plugin._virtual_client(virtual_port) as drive:
            drive.step(0.01)
            assert drive.time() == 0.01
    finally:
        for proc in (real, virtual):
            proc.terminate()
            proc.wait(timeout=20)
    sentence = str(info.value)
    assert sentence.startswith("usm_scenario: the drive runs the real clock (SYST:CLOC? REAL)")
    assert "virtual clock" in sentence and "--clock virtual" in sentence
