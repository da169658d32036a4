"""The paper's experiments, run on the emulator.

Each experiment is the sweep ``usmdrive sweep`` would run (its command line is kept
with the result), so every number of the report is one a user can reproduce:

- speed against frequency, no load, stator alone and rotor alone, swept down from above
  resonance as drives do; the best frequency is the vertex of the parabola through the
  fastest point and its neighbours;
- speed against load at the published torques (0–0.4 N·m) in each mode, and a finer
  load curve up to beyond stall in each mode (stall torque: the largest load of that
  curve at which the motor still turns);
- output power and efficiency against load, from the same curves;
- the start-up from rest (plant alone, a step of the ideal drive at the stator's
  resonance): stator wave amplitude and rotor speed against time, with the contact
  lifted (which must follow A (1 − exp(−t/τ)), τ = 2m/c) and with the rotor pressed on.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from usmdrive.modes import Mode
from usmdrive.params import Params
from usmdrive.plant import RPM_PER_RAD_S, Motor, ideal_drive
from usmdrive.report.figures import Startup
from usmdrive.report.published import LOAD_TABLES
from usmdrive.sweep import DriveKind, Point, Settings, default_phase, parse_values, run_settings

MODE_NAMES = {Mode.STAT: "stator alone", Mode.ROT: "rotor alone", Mode.DUAL: "dual",
              Mode.DIFF: "differential"}
#: the published experiments' drive amplitude, Vpp
VPP = 300.0
#: load torques of the published table, as ``sweep load --torque`` takes them
TABLE_TORQUES = "0:0.4:0.1"
#: mode -> drive frequency of its load experiments, Hz (DIFF: the dual drive's)
LOAD_FREQ_HZ = {Mode.STAT: 47500.0, Mode.ROT: 48000.0, Mode.DUAL: 47500.0, Mode.DIFF: 47500.0}
#: preload standing for "contact lifted" in the free start-up, N (the schema needs > 0)
LIFTED_PRELOAD_N = 1e-6
#: sample interval and length of the start-up, s
STARTUP_DT_S = 2e-5
STARTUP_S = 8e-3


@dataclass(frozen=True)
class Plan:
    """The sweeps of a report.

    Attributes
    ----------
    drive : DriveKind
        Chain (default) or ideal voltages.
    freq_stator, freq_rotor : str
        ``--freq`` of the frequency sweeps (downward), Hz.
    curve_torques : dict
        Mode -> ``--torque`` of the load curve, N·m.
    """

    drive: DriveKind
    freq_stator: str
    freq_rotor: str
    curve_torques: dict[Mode, str]

    @classmethod
    def full(cls, drive: DriveKind = DriveKind.CHAIN) -> Plan:
        """The report's grids: 100 Hz and 0.01 N·m steps (0.02 N·m for DIFF, slow to settle)."""
        curves = {m: "0:1.0:0.01" for m in (Mode.STAT, Mode.ROT, Mode.DUAL)}
        curves[Mode.DIFF] = "0:0.5:0.02"
        return cls(drive, "49000:46000:-100", "49500:46500:-100", curves)

    @classmethod
    def quick(cls, drive: DriveKind = DriveKind.CHAIN) -> Plan:
        """Coarse grids (250 Hz, 0.05–0.1 N·m) for a look in seconds."""
        curves = {m: "0:1.0:0.05" for m in (Mode.STAT, Mode.ROT, Mode.DUAL)}
        curves[Mode.DIFF] = "0:0.5:0.1"
        return cls(drive, "49000:46000:-250", "49500:46500:-250", curves)

    def sweeps(self) -> list[SweepDef]:
        """Every sweep of the plan, in the order they run."""
        out = [SweepDef("freq", Mode.STAT, self.freq_stator, 0.0),
               SweepDef("freq", Mode.ROT, self.freq_rotor, 0.0)]
        for mode in Mode:
            out.append(SweepDef("table", mode, TABLE_TORQUES, LOAD_FREQ_HZ[mode]))
        for mode in Mode:
            out.append(SweepDef("curve", mode, self.curve_torques[mode], LOAD_FREQ_HZ[mode]))
        return out


@dataclass(frozen=True)
class SweepDef:
    """One sweep: ``kind`` freq (``values`` Hz, at ``fixed`` N·m) or table/curve (``values``
    N·m at ``fixed`` Hz)."""

    kind: str
    mode: Mode
    values: str
    fixed: float

    @property
    def count(self) -> int:
        """Number of points."""
        return len(parse_values(self.values, "values"))

    def command(self, drive: DriveKind) -> str:
        """The ``usmdrive sweep`` command line giving the same points."""
        extra = "" if drive is DriveKind.CHAIN else " --drive ideal"
        if self.kind == "freq":
            return f"usmdrive sweep freq --mode {self.mode.value} --freq {self.values}{extra}"
        return (f"usmdrive sweep load --mode {self.mode.value} --freq {self.fixed:g} "
                f"--torque {self.values}{extra}")

    def settings(self, p: Params) -> list[Settings]:
        """The sweep's settings (as ``usmdrive sweep`` makes them)."""
        values = parse_values(self.values, "values")
        if self.kind == "freq":
            phase = default_phase(p.plant, self.mode, values[0])
            return [Settings(self.mode, f, VPP, phase, self.fixed) for f in values]
        phase = default_phase(p.plant, self.mode, self.fixed)
        return [Settings(self.mode, self.fixed, VPP, phase, t) for t in values]


@dataclass(frozen=True)
class SweepResult:
    """A sweep and its points."""

    sweep: SweepDef
    command: str
    points: tuple[Point, ...]

    @property
    def x(self) -> list[float]:
        """The swept values (Hz or N·m)."""
        if self.sweep.kind == "freq":
            return [pt.settings.freq_hz for pt in self.points]
        return [pt.settings.torque_nm for pt in self.points]

    @property
    def speeds(self) -> list[float]:
        """Mean speeds, rpm."""
        return [pt.speed_rpm for pt in self.points]


def peak(freqs: Sequence[float], speeds: Sequence[float]) -> tuple[float, float]:
    """Best frequency (Hz) and its speed (rpm): parabola vertex through the fastest point.

    At the edge of the swept band the fastest point itself is returned.
    """
    f = np.asarray(freqs, dtype=float)
    s = np.asarray(speeds, dtype=float)
    k = int(np.argmax(s))
    if k == 0 or k == len(s) - 1:
        return float(f[k]), float(s[k])
    y0, y1, y2 = s[k - 1 : k + 2]
    den = y0 - 2.0 * y1 + y2
    if den == 0.0:
        return float(f[k]), float(y1)
    step = f[k + 1] - f[k]
    shift = 0.5 * (y0 - y2) / den
    return float(f[k] + shift * step), float(y1 - 0.25 * (y0 - y2) * shift)


def stall(torques: Sequence[float], speeds: Sequence[float]) -> tuple[float, float]:
    """Largest swept load at which the motor turns, and the next swept load, N·m.

    The stall torque lies between the two; (last, inf) if it never stalled.
    """
    turning = [i for i, s in enumerate(speeds) if s > 0.0]
    if not turning:
        return 0.0, float(torques[0]) if torques else 0.0
    k = turning[-1]
    nxt = float(torques[k + 1]) if k + 1 < len(torques) else math.inf
    return float(torques[k]), nxt


def run_sweep(p: Params, sweep: SweepDef, drive: DriveKind,
              on_point: Callable[[Point], None] | None = None) -> SweepResult:
    """Run one sweep exactly as ``usmdrive sweep`` would."""
    points = run_settings(p, sweep.settings(p), drive, on_point)
    return SweepResult(sweep, sweep.command(drive), tuple(points))


def _lifted(p: Params) -> Params:
    contact = dataclasses.replace(p.plant.contact, preload_n=LIFTED_PRELOAD_N)
    return dataclasses.replace(p, plant=dataclasses.replace(p.plant, contact=contact))


def _step_response(motor: Motor, mode: Mode, freq_hz: float, n: int) -> tuple[list, list]:
    drive = ideal_drive(mode, freq_hz, VPP)
    amps, speeds = [], []
    for _ in range(n):
        motor.advance(STARTUP_DT_S, drive)
        out = motor.outputs(drive)
        amps.append(out.waves.stator_amplitude)
        speeds.append(out.speed_rad_s * RPM_PER_RAD_S)
    return amps, speeds


def startup(p: Params) -> Startup:
    """Start-up of the stator alone from rest at its resonance (ideal step drive)."""
    n = round(STARTUP_S / STARTUP_DT_S)
    freq = p.plant.stator.resonance_hz
    free_amp, _ = _step_response(Motor(_lifted(p).plant), Mode.STAT, freq, n)
    amp, speed = _step_response(Motor(p.plant), Mode.STAT, freq, n)
    t = [STARTUP_DT_S * (i + 1) for i in range(n)]
    return Startup(t, amp, free_amp, free_amp[-1], p.plant.stator.envelope_time_constant_s,
                   t, speed, p.plant.contact.preload_n)


def fitted_tau(t: Sequence[float], amplitude: Sequence[float], final: float) -> float:
    """τ of ``A (1 − exp(−t/τ))`` by least squares on ``ln(1 − a/A) = −t/τ`` (10–90 % rise)."""
    ts = np.asarray(t)
    a = np.asarray(amplitude) / final
    use = (a > 0.1) & (a < 0.9)
    y = np.log(1.0 - a[use])
    return float(-np.sum(ts[use] ** 2) / np.sum(ts[use] * y))


def rise_time(t: Sequence[float], values: Sequence[float], fraction: float = 1 - math.exp(-1)
              ) -> float:
    """First time ``values`` reach ``fraction`` of their final value, s (linear between)."""
    v = np.asarray(values, dtype=float)
    target = fraction * v[-1]
    k = int(np.argmax(v >= target))
    if k == 0:
        return float(t[0])
    return float(np.interp(target, v[k - 1 : k + 1], t[k - 1 : k + 1]))


def published_key(mode: Mode) -> str | None:
    """Key of the mode in the published tables (None for DIFF)."""
    entry = LOAD_TABLES.get(mode)
    return entry[0] if entry else None
