"""Sweeps: run the time-domain plant to steady running at each point of a grid.

Every point is integrated in time (no static formula): the motor starts from rest
with a soft start, then each point changes one setting and runs until the mean speed
over successive windows stops changing. Points follow in the order given, each from
the previous one's state, as a bench operator moving the dynamometer or the
frequency knob would; a point beyond stall therefore reads 0 until a lighter load
lets the motor restart.
"""

from __future__ import annotations

import copy
import dataclasses
import enum
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from usmdrive.errors import UsageError
from usmdrive.firmware_model.speed_ripple import peak_to_peak_pct
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params, PlantParams
from usmdrive.plant import RPM_PER_RAD_S, Drive, Motor, ideal_drive
from usmdrive.plant.phasing import best_phase_deg
from usmdrive.ranges import range_count, range_point

#: soft start ramp before the first point, s
RAMP_S = 0.1
#: averaging window for the steady-state test, s
WINDOW_S = 0.05
#: relative change of the window mean that counts as steady
STEADY_TOL = 1e-4
#: the longest a point may take to settle, s
MAX_SETTLE_S = 5.0
#: speed samples per ripple period in the ripple measurement
RIPPLE_SAMPLES = 40
#: the plant's longest integration step in the ripple measurement, per ripple period: its
#: adaptive step (tolerance on each step's change) smooths a sharp ripple (the
#: differential drive's 7.3 % at 0.1 N*m read 6.3 % with steps of a fortieth of a period, on
#: the set it was measured with)
RIPPLE_STEPS = 200
#: longest ripple measurement, s (a rotor turning less than one ripple period in it is
#: measured over this span instead)
RIPPLE_MAX_S = 5.0
#: admissible range and unit of each drive setting a sweep can take
SETTING_LIMITS = {
    "torque": (0.0, 2.0, "N*m"),
    "freq": (40000.0, 60000.0, "Hz"),
    "phase": (-180.0, 180.0, "deg"),
    "volt": (0.0, 350.0, "Vpp"),
}


def check_setting(name: str, values: Sequence[float]) -> None:
    """Refuse a value of setting ``name`` (a key of :data:`SETTING_LIMITS`) out of range."""
    lo, hi, unit = SETTING_LIMITS[name]
    for v in values:
        if not lo <= v <= hi:
            raise UsageError(f"--{name}: {v:g} {unit} is outside {lo:g}..{hi:g}")


@dataclass(frozen=True)
class Settings:
    """One operating point of an ideal drive."""

    mode: Mode
    freq_hz: float
    vpp: float
    phase_deg: float
    torque_nm: float
    direction: Direction = Direction.FWD

    def drive(self) -> Drive:
        return ideal_drive(
            self.mode, self.freq_hz, self.vpp, self.phase_deg, self.direction, self.torque_nm
        )


@dataclass(frozen=True)
class Point:
    """Steady running at one setting.

    Attributes
    ----------
    settings : Settings
        The operating point.
    speed_rpm : float
        Mean rotor speed over the last window, rpm.
    torque_nm : float
        Mean shaft torque at the dynamometer, N·m.
    power_w : float
        Mean mechanical output power, W.
    settle_s : float
        Simulated time the point took to settle, s.
    input_power_w : float
        Mean electrical input power, W: the 12 V supply of the bridges when the drive
        goes through the power chain, the real power into the piezo groups with an
        ideal drive (NaN when not measured).
    ripple_pct : float
        Peak-to-peak speed over the mean speed at steady state, %, over whole ripple
        periods (:func:`ripple_period_s`) spanning at least the settling window; 0 when
        the rotor stands still (NaN when not measured).
    """

    settings: Settings
    speed_rpm: float
    torque_nm: float
    power_w: float
    settle_s: float
    input_power_w: float = math.nan
    ripple_pct: float = math.nan

    @property
    def efficiency(self) -> float:
        """Mechanical output over electrical input power, 1 (NaN without an input)."""
        if not self.input_power_w > 0.0:
            return math.nan
        return self.power_w / self.input_power_w


def default_phase(plant: PlantParams, mode: Mode, freq_hz: float) -> float:
    """φ to use when none is given: the motor's best phase in dual modes, else 0."""
    if mode in (Mode.DUAL, Mode.DIFF):
        return best_phase_deg(Motor(plant), freq_hz)
    return 0.0


#: ``advance(dt)`` moves a run on by ``dt`` seconds and returns (speed rad/s, shaft
#: torque N·m, electrical input power W)
Advance = Callable[[float], tuple[float, float, float]]


def _window_means(advance: Advance, window: float) -> tuple[float, float, float, float]:
    """Ten sub-steps of one window; mean speed (rad/s), torque (N·m), power and input (W)."""
    n = 10
    speeds = np.empty(n)
    torques = np.empty(n)
    inputs = np.empty(n)
    for i in range(n):
        speeds[i], torques[i], inputs[i] = advance(window / n)
    return (float(speeds.mean()), float(torques.mean()), float((speeds * torques).mean()),
            float(inputs.mean()))


def _settle_windows(advance: Advance, window: float) -> tuple[float, float, float, float, float]:
    """Windows until the mean speed is steady; (speed, torque, power, input, time)."""
    elapsed = window
    prev = _window_means(advance, window)
    while elapsed < MAX_SETTLE_S:
        cur = _window_means(advance, window)
        elapsed += window
        if abs(cur[0] - prev[0]) <= STEADY_TOL * max(abs(cur[0]), 1e-3) + 1e-9:
            return (*cur, elapsed)
        prev = cur
    return (*prev, elapsed)


def ripple_period_s(speed_rad_s: float, wave_number: int) -> float:
    """Period of the speed ripple at rotor speed ``speed_rad_s`` (rad/s), s.

    Counter-running waves meet at a place fixed to the rotor: the summed wave at the
    contact swells once every π/n of rotor angle (``n`` the wave number), so that is the
    ripple's period in angle whatever the mode (a mode without a counter-running wave
    shows none).
    """
    return math.pi / (wave_number * abs(speed_rad_s))


def _ripple_pct(advance: Advance, speed_rad_s: float, wave_number: int, window: float
                ) -> float:
    """Peak-to-peak over mean of the speed (%) sampled over whole ripple periods spanning
    at least ``window`` s, from steady running at mean ``speed_rad_s`` (rad/s)."""
    if speed_rad_s == 0.0:
        return 0.0
    period = ripple_period_s(speed_rad_s, wave_number)
    periods = max(1, math.ceil(window / period - 1e-9))
    span = min(periods * period, RIPPLE_MAX_S)
    n = RIPPLE_SAMPLES * periods
    return peak_to_peak_pct([advance(span / n)[0] for _ in range(n)])


def piezo_power_w(drive: Drive, group_currents: Sequence[complex]) -> float:
    """Real power into the four piezo groups, W (peak phasors: ½ Re V I*)."""
    volts = (drive.va, drive.vb, drive.vap, drive.vbp)
    return float(sum(0.5 * (v * i.conjugate()).real
                     for v, i in zip(volts, group_currents, strict=True)))


def settle(
    motor: Motor, drive: Drive, window: float = WINDOW_S
) -> tuple[float, float, float, float]:
    """Run until the window mean speed is steady; returns (speed, torque, power, time)."""
    speed, torque, power, _, elapsed = _settle_plant(motor, drive, window)
    return speed, torque, power, elapsed


def _plant_advance(motor: Motor, drive: Drive) -> Advance:
    def advance(dt: float) -> tuple[float, float, float]:
        motor.advance(dt, drive)
        out = motor.outputs(drive)
        return out.speed_rad_s, out.shaft_torque_nm, piezo_power_w(drive, out.group_currents)

    return advance


def _engine_advance(engine, bus_voltage_v: float) -> Advance:
    """Advance of a run through the power chain: speed and torque as the bench
    instruments read them, input power from the 12 V supply (``bus_voltage_v``, V)."""
    def advance(dt: float) -> tuple[float, float, float]:
        engine.step(dt)
        firmware = engine.firmware
        bench = firmware.bench  # what the bench instruments read now
        supply_w = bus_voltage_v * sum(firmware.chain.supply_currents)
        return bench.speed_rpm / RPM_PER_RAD_S, bench.torque_nm, supply_w

    return advance


def _settle_plant(
    motor: Motor, drive: Drive, window: float
) -> tuple[float, float, float, float, float]:
    return _settle_windows(_plant_advance(motor, drive), window)


class Sweep:
    """A bench run through a sequence of settings on one motor."""

    def __init__(self, plant: PlantParams) -> None:
        self.motor = Motor(plant)
        self._started = False

    def run(self, settings: Sequence[Settings], ripple: bool = True) -> list[Point]:
        """Steady running at each setting in order; ``ripple=False`` leaves
        ``ripple_pct`` NaN (not measured) for callers that do not use it."""
        points = []
        for s in settings:
            drive = s.drive()
            if not self._started:
                rest = drive._replace(va=0j, vb=0j, vap=0j, vbp=0j)
                self.motor.advance(RAMP_S, rest, drive)
                self._started = True
            # A differential drive ripples with the rotor angle: average over longer windows.
            window = 0.5 if s.mode is Mode.DIFF else WINDOW_S
            speed, torque, power, p_in, t = _settle_plant(self.motor, drive, window)
            ripple_pct = self._measure_ripple(drive, speed, window) if ripple else math.nan
            points.append(Point(s, speed * RPM_PER_RAD_S, torque, power, t, p_in, ripple_pct))
        return points

    def _measure_ripple(self, drive: Drive, speed_rad_s: float, window: float) -> float:
        # measured on a copy: the sweep goes on from the point as it settled
        probe = copy.deepcopy(self.motor)
        if speed_rad_s != 0.0:
            period = ripple_period_s(speed_rad_s, probe.wave_number)
            probe.max_step = min(probe.max_step, period / RIPPLE_STEPS)
        return _ripple_pct(_plant_advance(probe, drive), speed_rad_s, probe.wave_number,
                           window)


def differential_speeds(plant: PlantParams, torque_nm: float, freq_hz: float = 47500.0,
                        duration_s: float = 2.0, sample_s: float = 0.005) -> np.ndarray:
    """Rotor speed (rpm) of the differential drive sampled over ``duration_s`` s of running.

    From rest: a 0.1 s soft start at 300 Vpp and the best phase, 0.5 s of settling, then
    a sample every ``sample_s`` s. The counter-running waves make the speed ripple with
    the rotor angle, so the figure of this mode is the mean of these samples.
    """
    drive = Settings(Mode.DIFF, freq_hz, 300.0, default_phase(plant, Mode.DIFF, freq_hz),
                     torque_nm).drive()
    motor = Motor(plant)
    motor.advance(RAMP_S, drive._replace(va=0j, vb=0j, vap=0j, vbp=0j), drive)
    settle(motor, drive, 0.5)
    speeds = np.empty(round(duration_s / sample_s))
    for i in range(speeds.size):
        motor.advance(sample_s, drive)
        speeds[i] = motor.x[8] * RPM_PER_RAD_S
    return speeds


def parse_values(text: str, name: str) -> list[float]:
    """Parse a comma list of numbers and inclusive ``start:stop:step`` ranges into floats.

    ``47500:46600:-50,46650:47500:50`` sweeps down and back up.
    """
    text = text.strip()
    values: list[float] = []
    for item in text.split(","):
        values.extend(_parse_item(item.strip(), name, text))
        if len(values) > 100000:
            raise UsageError(f"--{name}: more than 100000 points")
    return values


def _parse_item(item: str, name: str, text: str) -> list[float]:
    bad = UsageError(f"--{name}: expected start:stop:step or a comma list of numbers, got {text!r}")
    if ":" in item:
        parts = item.split(":")
        if len(parts) != 3:
            raise bad
        try:
            start, stop, step = (float(p) for p in parts)
        except ValueError:
            raise bad from None
        if not (np.isfinite(start) and np.isfinite(stop) and np.isfinite(step)):
            raise UsageError(f"--{name}: values must be finite numbers, got {text!r}")
        count = range_count(start, stop, step)
        if count == 0:
            raise UsageError(f"--{name}: step {step:g} does not lead from {start:g} to {stop:g}")
        if count > 100000:
            raise UsageError(f"--{name}: {count} points is too many (at most 100000)")
        # by integer index, exact in decimal: no 0.30000000000000004 in tables and files
        return [range_point(start, step, i) for i in range(count)]
    try:
        value = float(item)
    except ValueError:
        raise bad from None
    if not np.isfinite(value):
        raise UsageError(f"--{name}: values must be finite numbers, got {text!r}")
    return [value]


class ChainSweep:
    """The same bench run, with the voltages made by the power chain.

    The drive goes through the whole engine — firmware feed-forward, PWM, bridges,
    matching network — so clock quantisation, dead time and the network's loading by
    the motor are in every point. This is what ``usmdrive sweep`` runs.

    Parameters
    ----------
    params : Params
        The full parameter set.
    """

    def __init__(self, params: Params) -> None:
        from usmdrive.sim import Engine

        self.engine = Engine(params)
        self.bus_voltage_v = params.power.bridge.bus_voltage_v
        self._advance = _engine_advance(self.engine, self.bus_voltage_v)
        self._started = False

    def run(self, settings: Sequence[Settings], ripple: bool = True) -> list[Point]:
        """Steady running at each setting in order; ``ripple=False`` leaves
        ``ripple_pct`` NaN (not measured) for callers that do not use it."""
        firmware = self.engine.firmware
        points = []
        for s in settings:
            firmware.settings = dataclasses.replace(
                firmware.settings,
                frequency_hz=s.freq_hz,
                phase_deg=s.phase_deg,
                voltage_vpp=s.vpp,
                mode=s.mode,
                direction=s.direction,
                load_torque_nm=s.torque_nm,
                output=True,
                ramp_s=RAMP_S,
            )
            if not self._started:
                self.engine.step(RAMP_S)
                self._started = True
            window = 0.5 if s.mode is Mode.DIFF else WINDOW_S
            speed, torque, power, p_in, elapsed = _settle_windows(self._advance, window)
            ripple_pct = math.nan
            if ripple:  # measured on a copy: the sweep goes on from the point as it settled
                probe = copy.deepcopy(self.engine)
                ripple_pct = _ripple_pct(_engine_advance(probe, self.bus_voltage_v), speed,
                                         probe.motor.wave_number, window)
            points.append(Point(s, speed * RPM_PER_RAD_S, torque, power, elapsed, p_in,
                                ripple_pct))
        return points


class DriveKind(enum.Enum):
    """What makes the piezo voltages of a sweep."""

    CHAIN = "chain"  #: firmware, PWM, bridges and matching network (the engine)
    IDEAL = "ideal"  #: perfect sinusoids at the piezo groups (the plant alone)


def run_settings(params: Params, settings: Sequence[Settings],
                 drive: DriveKind = DriveKind.CHAIN,
                 on_point: Callable[[Point], None] | None = None,
                 ripple: bool = True) -> list[Point]:
    """Steady running at each setting in order, on one motor started from rest.

    This is what ``usmdrive sweep load|freq|phase`` runs; the report calls it too, so
    its tables are the sweep's numbers. ``on_point`` is called after each point (a
    progress bar); the points are the same with or without it. ``ripple=False`` skips
    the ripple measurement (``ripple_pct`` NaN).
    """
    runner = ChainSweep(params) if drive is DriveKind.CHAIN else Sweep(params.plant)
    points = []
    for s in settings:  # one at a time on the same runner: the same run as all at once
        (point,) = runner.run([s], ripple=ripple)
        points.append(point)
        if on_point is not None:
            on_point(point)
    return points
