"""The reference trackers in closed loop against a live virtual-clock emulator."""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import pytest

from usmdrive import params
from usmdrive.control import PhaseTracker, SpeedTracker, motional_phase_deg
from usmdrive.control.trackers import SAMPLE_QUERY, TrackingError
from usmdrive.host import DriveClient
from usmdrive.testing.plugin import EmulatedDrive

C0 = params.load().plant.stator.clamped_capacitance_f


class _Flank:
    """A drive on a resonance flank, in memory: speed linear in the produced frequency.

    The PWM makes ``f_clk / N``; the speed falls by ``slope`` %/Hz above ``f0`` and drifts
    down by ``drift`` %/s (a warming stator); the motional phase sits far from the edge.
    """

    clock_hz = 100e6

    def __init__(self, target: float, slope: float, drift: float) -> None:
        self.target, self.slope, self.drift = target, slope, drift
        self.t = 0.0
        self.n = round(self.clock_hz / 47500.0)

    def produced(self) -> float:
        return self.clock_hz / self.n

    def frequency(self) -> float:
        return self.produced()

    def set_frequency(self, hz: float) -> None:
        self.n = round(self.clock_hz / hz)

    def step(self, seconds: float) -> None:
        self.t += seconds

    def time(self) -> float:
        return self.t

    def measure_frequency(self) -> float:
        return self.produced()

    def measure_speed(self) -> float:
        # on target at 47.7 kHz at t = 0, then falling as the resonance drifts away
        pct = -self.slope * (self.produced() - 47700.0) - self.drift * self.t
        return self.target * (1.0 + pct / 100.0)

    def measure_voltage(self) -> float:
        return 300.0

    def measure_ac_current(self) -> float:
        return 0.1

    def measure_phase(self) -> float:
        # with c0 = 0 this is the motional phase: far above the edge, 0.09 deg/Hz
        return self.phase0 - 0.09 * (self.produced() - 47700.0)

    phase0 = -30.0  #: motional phase at 47.7 kHz, deg

    def query_floats(self, line: str) -> list[float]:
        # the trackers' one-line sample, answered unit by unit as the drive does
        assert line == SAMPLE_QUERY, line
        return [
            self.measure_frequency(),
            self.measure_voltage(),
            self.measure_speed(),
            self.measure_phase(),
            self.measure_ac_current(),
            self.time(),
        ]


@pytest.mark.parametrize("step_pct", [1.5, 2.5, 3.5])
def test_speed_tracker_keeps_the_count_nearest_the_set_point(step_pct: float) -> None:
    # One counter step (f^2 / f_clk, 22.6 Hz here) moves the speed by step_pct: the best
    # count is never more than half a step's effect off, and the tracker finds it.
    drive = _Flank(target=23.0, slope=step_pct / 22.6, drift=0.01)
    tracker = SpeedTracker(drive, c0_f=0.0, target_rpm=23.0, period_s=0.1)  # type: ignore[arg-type]
    result = tracker.run(300.0)
    assert result.lock_time_s is not None and result.lock_time_s < 10.0
    settled = [s for s in result.samples if s["elapsed_s"] > 20.0]
    worst = max(abs(s["speed_rpm"] / 23.0 - 1.0) * 100.0 for s in settled)
    assert worst < 0.5 * step_pct + tracker.margin_pct + 0.05
    steps = sum(a["freq_hz"] != b["freq_hz"] for a, b in itertools.pairwise(settled))
    assert steps <= 300.0 * 0.01 / step_pct + 2  # one step per step's worth of drift


def test_speed_tracker_holds_an_unreachable_set_point_at_the_pull_out_edge() -> None:
    # The set point is 10 % above the speed at 47.7 kHz, and one count below that the
    # motional phase is past the edge (-8 deg): the tracker parks on the last count before
    # the edge (it stepped across and was sent back at every other sample before).
    drive = _Flank(target=23.0 / 1.1, slope=2.5 / 22.6, drift=0.0)
    drive.phase0 = -9.0
    tracker = SpeedTracker(drive, c0_f=0.0, target_rpm=23.0, period_s=0.1)  # type: ignore[arg-type]
    result = tracker.run(60.0)
    late = [s for s in result.samples if s["elapsed_s"] > 20.0]
    assert len({s["freq_hz"] for s in late}) == 1
    assert all(s["motional_phase_deg"] <= tracker.edge_deg for s in late)
    assert late[-1]["freq_hz"] == pytest.approx(100e6 / round(100e6 / 47700.0))


def test_counter_step_lands_on_the_neighbouring_count() -> None:
    drive = _Flank(target=23.0, slope=0.1, drift=0.0)
    tracker = SpeedTracker(drive, c0_f=0.0, target_rpm=23.0)  # type: ignore[arg-type]
    produced = 100e6 / 2105
    for counts in (-2, -1, 1, 2):
        assert round(100e6 / tracker.counter_step(produced, counts)) == 2105 - counts
    # a drive with a 20 % faster clock still moves by one count
    faster = 120e6 / 2526
    assert round(120e6 / tracker.counter_step(faster, -1)) == 2527


def test_motional_phase_removes_the_clamped_capacitance() -> None:
    import cmath
    import math

    f, r1 = 47500.0, 1500.0
    omega = 2 * math.pi * f
    y = 1j * omega * C0 + 1 / r1  # at resonance: C0 in parallel with R1
    v_pp = 300.0
    i = abs(y) * 150.0
    raw = math.degrees(cmath.phase(y))
    assert raw > 45.0  # the raw phase is far from zero at resonance
    assert motional_phase_deg(v_pp, i, raw, f, C0) == pytest.approx(0.0, abs=1e-9)


@pytest.mark.usm_scenario(resonance_offset_hz=-300.0)
def test_phase_tracker_locks_on_a_shifted_resonance(usm_drive) -> None:
    usm_drive.set_load_torque(0.2)
    usm_drive.set_output(True)
    usm_drive.step(0.3)
    result = PhaseTracker(usm_drive, c0_f=C0).run(2.0)
    resonance = params.load().plant.stator.resonance_hz - 300.0
    assert result.lock_time_s is not None and result.lock_time_s < 1.0
    assert result.phase_error_deg_max < 5.0
    assert abs(result.freq_final_hz - resonance) < 60.0
    assert not result.pulled_out


@pytest.mark.usm_scenario(load=[(0.0, 0.1), (2.0, 0.1), (2.2, 0.25)])
def test_speed_tracker_holds_its_set_point_through_a_load_step(usm_drive) -> None:
    usm_drive.set_output(True)
    usm_drive.step(0.3)
    result = SpeedTracker(usm_drive, c0_f=C0, target_rpm=22.0).run(4.0)
    assert result.lock_time_s is not None
    late = [s["speed_rpm"] for s in result.samples if s["elapsed_s"] > 3.0]
    assert all(abs(v - 22.0) / 22.0 < 0.03 for v in late)
    assert all(s["motional_phase_deg"] < 0.0 for s in result.samples)  # never below resonance
    assert not result.pulled_out


def test_track_command_prints_one_json_object(tmp_path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    try:
        port = proc.stdout.readline().strip()
        out = subprocess.run(
            [
                sys.executable,
                "-m",
                "usmdrive",
                "track",
                port,
                "--method",
                "phase",
                "--duration",
                "1",
                "--virtual",
                "--json",
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert out.returncode == 0, out.stderr
        metrics = json.loads(out.stdout)
        for key in (
            "lock_time_s",
            "speed_error_pct_max",
            "phase_error_deg_max",
            "freq_final_hz",
            "pulled_out",
        ):
            assert key in metrics
        bad = subprocess.run(
            [sys.executable, "-m", "usmdrive", "track", port, "--method", "speed", "--virtual"],
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert bad.returncode == 2 and "needs --target" in bad.stderr
    finally:
        proc.terminate()
        proc.wait(timeout=20)


def _serve(clock: str) -> tuple[subprocess.Popen, str]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "usmdrive", "serve", "--clock", clock],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert proc.stdout is not None
    return proc, proc.stdout.readline().strip()


@pytest.mark.parametrize(
    ("clock", "flags", "names"),
    [
        # a virtual-clock drive tracked in real time: the motor would never move
        ("virtual", [], ("virtual clock", "real clock", "add --virtual")),
        # a real-clock drive tracked with SYST:STEP: every step would be refused (a real
        # clock server is slow to share two cores with)
        pytest.param(
            "real",
            ["--virtual"],
            ("real clock", "virtual clock", "drop --virtual"),
            marks=pytest.mark.slow,
        ),
    ],
)
def test_track_refuses_a_drive_whose_clock_is_not_the_runs(clock, flags, names) -> None:
    proc, port = _serve(clock)
    try:
        done = subprocess.run(
            [
                sys.executable,
                "-m",
                "usmdrive",
                "track",
                port,
                "--duration",
                "0.2",
                "--json",
                *flags,
            ],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert done.returncode == 2, done.stdout
        assert done.stdout == ""  # no result
        line = done.stderr.strip()
        assert "\n" not in line
        for name in names:
            assert name in line, line
    finally:
        proc.terminate()
        proc.wait(timeout=20)


class _FrozenClock(_Flank):
    """A drive whose simulated time never moves (a virtual clock nobody steps)."""

    def step(self, seconds: float) -> None:
        pass


@pytest.mark.parametrize("virtual", [True, False])
def test_a_run_in_which_simulated_time_stands_still_is_an_error(virtual: bool) -> None:
    drive = _FrozenClock(target=23.0, slope=0.1, drift=0.0)
    tracker = PhaseTracker(
        drive,
        c0_f=0.0,
        virtual=virtual,  # type: ignore[arg-type]
        sleep=lambda s: None,
    )
    with pytest.raises(TrackingError, match="simulated time did not advance"):
        tracker.run(1.0)


def test_tracker_times_are_whole_periods_without_float_noise() -> None:
    drive = _Flank(target=23.0, slope=0.1, drift=0.0)
    result = PhaseTracker(drive, c0_f=0.0, period_s=0.1).run(1.0)  # type: ignore[arg-type]
    assert [s["elapsed_s"] for s in result.samples] == [
        0.1,
        0.2,
        0.3,
        0.4,
        0.5,
        0.6,
        0.7,
        0.8,
        0.9,
        1.0,
    ]


class _Calls:
    """A drive object that is not a DriveClient: the tracker makes one call per command."""

    def __init__(self, drive: DriveClient) -> None:
        self._drive = drive

    def __getattr__(self, name: str):
        return getattr(self._drive, name)


def _tracked(tmp_path: Path, proxy: bool) -> tuple[list[dict[str, float]], list[str]]:
    """Samples of one second of speed tracking on a fresh emulator, and the lines sent."""
    served = EmulatedDrive(["--clock", "virtual"], tmp_path)
    sent: list[str] = []
    try:
        with DriveClient(served.port, timeout=60.0) as drive:
            drive.set_load_torque(0.2)
            drive.set_output(True)
            drive.step(0.3)
            send = drive._send

            def recording(*lines: str) -> None:
                sent.extend(lines)
                send(*lines)

            drive._send = recording  # type: ignore[method-assign]
            tracker = SpeedTracker(_Calls(drive) if proxy else drive, c0_f=C0, target_rpm=22.0)
            return tracker.run(1.0).samples, sent
    finally:
        served.stop()


def test_one_line_per_period_tracks_exactly_as_one_call_per_command(tmp_path: Path) -> None:
    (tmp_path / "calls").mkdir()
    (tmp_path / "lines").mkdir()
    by_calls, _ = _tracked(tmp_path / "calls", proxy=True)
    by_lines, sent = _tracked(tmp_path / "lines", proxy=False)
    assert by_lines == by_calls  # the same samples, bit for bit
    steps = [line for line in sent if "SYST:STEP 0.02" in line]
    assert len(steps) == len(by_lines) == 50
    # every period is one line: its frequency (from the second on), step and sample
    assert all(line.endswith(f";:{SAMPLE_QUERY};:SYST:ERR?") for line in steps)
    assert all(line.startswith("FREQ ") for line in steps[1:])
    assert not any("MEAS:" in line for line in sent if line not in steps)
