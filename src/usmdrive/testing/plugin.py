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

A scenario written as a TOML file (the format of ``usmdrive serve --scenario``) is
given by its path, positionally or as ``file=``; a relative path is taken from the
test module's directory::

    @pytest.mark.usm_scenario("scenarios/load_step.toml")
    def test_with_a_scenario_file(usm_drive): ...

``params=PATH`` in the marker runs a different motor (a TOML overlay). Any other
argument, a second positional one, or a file together with inline breakpoints is
refused with a :class:`pytest.UsageError`.

``pytest --usm-port PATH`` points the fixture at a drive that already runs (an
emulator started by hand, a bench): no process is started, no scenario can be applied,
and the drive must run the virtual clock (``SYST:CLOC?`` ``VIRT``), or the fixture
refuses it.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from usmdrive.errors import UsmdriveError
from usmdrive.host import DriveClient
from usmdrive.host.served import stop_process
from usmdrive.sim.scenario import load_scenario, write_scenario

MARKER = "usm_scenario"
#: reply timeout of the fixture's client: long SYST:STEP calls take wall time, s
CLIENT_TIMEOUT_S = 120.0
#: the marker's inline scenario: breakpoints and start values
INLINE_OPTIONS = frozenset({"load", "ambient", "resonance_offset_hz", "initial_temp_c"})
#: the pytest option that points the fixture at a drive already running
PORT_OPTION = "--usm-port"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.getgroup("usmdrive").addoption(
        PORT_OPTION,
        metavar="PATH",
        default=None,
        help="run usm_drive tests against the virtual-clock drive on this port instead "
        "of starting an emulator per test",
    )


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line(
        "markers",
        f"{MARKER}([FILE], file=None, load=[(t, N*m)], ambient=[(t, degC)],"
        " resonance_offset_hz=0, initial_temp_c=None, params=None):"
        " scenario of the usm_drive fixture (a TOML file or inline breakpoints)",
    )


def scenario_arguments(
    marker: pytest.Mark | None, test_dir: Path
) -> tuple[Path | None, dict[str, object], object | None]:
    """What a ``usm_scenario`` marker asks for: (scenario file, inline options, params).

    Raises
    ------
    pytest.UsageError
        For an unknown keyword, more than one positional argument, a positional
        argument that is not a path, a file given twice or together with inline
        breakpoints, or a scenario file that does not load.
    """
    if marker is None:
        return None, {}, None
    options = dict(marker.kwargs)
    params_file = options.pop("params", None)
    file = options.pop("file", None)
    unknown = sorted(set(options) - INLINE_OPTIONS)
    if unknown:
        raise pytest.UsageError(
            f"{MARKER}: unknown keyword argument {unknown[0]!r}; it takes a scenario file "
            f"(positional or file=), params= and {', '.join(sorted(INLINE_OPTIONS))}"
        )
    if len(marker.args) > 1:
        raise pytest.UsageError(
            f"{MARKER}: takes at most one positional argument, the "
            f"scenario file; got {len(marker.args)}: {marker.args!r}"
        )
    if marker.args:
        if file is not None:
            raise pytest.UsageError(
                f"{MARKER}: the scenario file is given twice (positional and file=)"
            )
        file = marker.args[0]
    if file is None:
        return None, options, params_file
    if not isinstance(file, str | os.PathLike):
        raise pytest.UsageError(
            f"{MARKER}: the positional argument is a scenario file path, got {file!r}"
        )
    if options:
        raise pytest.UsageError(
            f"{MARKER}: give a scenario file or inline {'/'.join(sorted(options))}, not both"
        )
    path = Path(file)
    path = path if path.is_absolute() else test_dir / path
    try:
        load_scenario(path)
    except UsmdriveError as exc:
        raise pytest.UsageError(f"{MARKER}: {exc}") from exc
    return path, {}, params_file


class EmulatedDrive:
    """A running emulator process (the fixture's handle on it).

    Its stderr goes to ``serve.stderr`` in ``cwd``, never to a pipe nobody reads while
    the test runs (a chatty server would block on a full one).
    """

    def __init__(self, args: list[str], cwd: Path) -> None:
        self.stderr_path = cwd / "serve.stderr"
        with self.stderr_path.open("w") as err:
            self.process = subprocess.Popen(
                [sys.executable, "-m", "usmdrive", "serve", *args],
                stdout=subprocess.PIPE,
                stderr=err,
                text=True,
                cwd=cwd,
            )
        assert self.process.stdout is not None
        self.port = self.process.stdout.readline().strip()
        if not self.port:
            self.process.wait(timeout=30)
            raise RuntimeError(f"usmdrive serve did not start: {self._stderr().strip()}")

    def _stderr(self) -> str:
        return self.stderr_path.read_text(errors="replace")

    def stop(self) -> str:
        """Stop the emulator; returns what it wrote to stderr."""
        stop_process(self.process)
        return self._stderr()


def _virtual_client(port: str) -> DriveClient:
    """A client to the drive on ``port``, which must run the virtual clock."""
    client = DriveClient(port, timeout=CLIENT_TIMEOUT_S)
    try:
        client.require_clock(
            virtual=True,
            advice="the usm_drive fixture steps time with "
            "SYST:STEP: serve the drive with --clock virtual",
        )
    except UsmdriveError as exc:
        client.close()
        raise pytest.UsageError(f"{MARKER}: {exc}") from exc
    return client


@pytest.fixture
def usm_drive(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[DriveClient]:
    """A connected client to a fresh virtual-clock emulator running the marked scenario."""
    marker = request.node.get_closest_marker(MARKER)
    scenario, options, params_file = scenario_arguments(marker, request.path.parent)
    external = request.config.getoption(PORT_OPTION)
    if external is not None:
        if marker is not None:
            raise pytest.UsageError(
                f"{MARKER}: a scenario cannot be applied to the drive given with {PORT_OPTION}"
            )
        client = _virtual_client(external)
        try:
            yield client
        finally:
            client.close()
        return
    if scenario is None:
        scenario = write_scenario(tmp_path / "usm_scenario.toml", **options)  # type: ignore[arg-type]
    args = ["--clock", "virtual", "--scenario", str(scenario)]
    if params_file is not None:
        args += ["--params", str(params_file)]
    drive = EmulatedDrive(args, tmp_path)
    try:
        client = _virtual_client(drive.port)
    except BaseException:
        drive.stop()
        raise
    try:
        yield client
    finally:
        client.close()
        drive.stop()
