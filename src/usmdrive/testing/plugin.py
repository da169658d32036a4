"""pytest plugin: a live emulated drive for controller tests.

Installed with usmdrive (entry point ``pytest11``), it gives every test suite the
fixture ``usm_drive``: a ``usmdrive serve --clock virtual`` in a subprocess, reached
through its pty by a connected :class:`~usmdrive.host.DriveClient`, torn down after the
test. Time only advances when the test (or the controller under test) sends
``SYST:STEP``, so the test is deterministic and runs much faster than real time.

A scenario is chosen with the ``usm_scenario`` marker::

    @pytest.mark.usm_scenario(load=[(0, 0.0), (2, 0.2)], ambient=[(0, 25.0)],
                              resonance_offset_hz=-200.0)
    def test_my_tracker_holds_speed(usm_drive):
        usm_drive.set_output(True)
        usm_drive.step(1.0)
        assert usm_drive.measure_speed() > 20

``params=PATH`` in the marker runs a different motor (a TOML overlay).
"""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from usmdrive.host import DriveClient
from usmdrive.sim.scenario import write_scenario

MARKER = "usm_scenario"
#: reply timeout of the fixture's client: long SYST:STEP calls take wall time, s
CLIENT_TIMEOUT_S = 120.0


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}(load=[(t, N*m)], ambient=[(t, degC)], resonance_offset_hz=0,"
        " initial_temp_c=None, params=None):"
        " scenario of the usm_drive fixture",
    )


class EmulatedDrive:
    """A running emulator process (the fixture's handle on it)."""

    def __init__(self, args: list[str], cwd: Path) -> None:
        # stderr to a file: an unread pipe would fill while the test runs.
        self._stderr = open(cwd / "usmdrive-serve.err", "w+")  # noqa: SIM115 (closed in stop)
        self.process = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", *args],
            stdout=subprocess.PIPE, stderr=self._stderr, text=True, cwd=cwd,
        )
        assert self.process.stdout is not None
        self.port = self.process.stdout.readline().strip()
        if not self.port:
            self.process.wait(timeout=30)
            raise RuntimeError(f"usmdrive serve did not start: {self.stop().strip()}")

    def stop(self) -> str:
        """Stop the emulator; returns what it wrote to stderr."""
        stop_process(self.process)
        self._stderr.seek(0)
        text = self._stderr.read()
        self._stderr.close()
        return text


def stop_process(process: subprocess.Popen, timeout_s: float = 30.0) -> str:
    """SIGTERM an emulator process, SIGKILL it if it has not exited within ``timeout_s``
    seconds; returns its stderr (``process.returncode`` tells how it ended)."""
    process.terminate()
    try:
        _, err = process.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        process.kill()
        _, err = process.communicate()
    return err


@pytest.fixture
def usm_drive(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[DriveClient]:
    """A connected client to a fresh virtual-clock emulator running the marked scenario."""
    marker = request.node.get_closest_marker(MARKER)
    options = dict(marker.kwargs) if marker is not None else {}
    params_file = options.pop("params", None)
    unknown = set(options) - {"load", "ambient", "resonance_offset_hz", "initial_temp_c"}
    if unknown:
        raise pytest.UsageError(f"{MARKER}: unknown option {sorted(unknown)[0]!r}")
    scenario = write_scenario(tmp_path / "usm_scenario.toml", **options)
    args = ["--clock", "virtual", "--scenario", str(scenario)]
    if params_file is not None:
        args += ["--params", str(params_file)]
    drive = EmulatedDrive(args, tmp_path)
    client = DriveClient(drive.port, timeout=CLIENT_TIMEOUT_S)
    try:
        yield client
    finally:
        client.close()
        drive.stop()
