"""Scenarios: what the bench does to the motor over simulated time.

A scenario is a small TOML file a test or a user writes to put a controller under
stress: a disturbance load profile from the dynamometer, an ambient temperature
profile, and start conditions of the motor. ``usmdrive serve --scenario FILE`` runs
it; the pytest fixture ``usm_drive`` writes one from keyword arguments.

Format (every table optional)::

    [start]
    resonance_offset_hz = -150.0   # both vibrators' resonances moved, Hz
    initial_temp_c = 25.0          # vibrators' temperature at start (default: ambient)

    [[load]]                       # breakpoints of the disturbance torque, N*m
    t = 0.0                        # simulated time, s
    torque_nm = 0.0
    [[load]]
    t = 30.0
    torque_nm = 0.2

    [[ambient]]                    # breakpoints of the bench temperature, degC
    t = 0.0
    temp_c = 25.0

Profiles are piecewise linear between breakpoints and hold their last value. The
disturbance torque adds to the host's ``LOAD:TORQ`` set point (the dynamometer's brake
is the sum; it still only brakes).
"""

from __future__ import annotations

import bisect
import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from usmdrive.errors import ParameterError
from usmdrive.params import Params
from usmdrive.params.schema import finite_float, read_toml, shown

MAX_BREAKPOINTS = 10000


@dataclass(frozen=True)
class Profile:
    """A piecewise-linear function of simulated time, held beyond its ends.

    Attributes
    ----------
    times : tuple of float
        Breakpoint times, s, strictly increasing.
    values : tuple of float
        Values at the breakpoints.
    """

    times: tuple[float, ...]
    values: tuple[float, ...]

    def __call__(self, t: float) -> float:
        times, values = self.times, self.values
        if not times:
            return 0.0
        k = bisect.bisect_right(times, t)
        if k == 0:
            return values[0]
        if k == len(times):
            return values[-1]
        t0, t1 = times[k - 1], times[k]
        f = (t - t0) / (t1 - t0)
        return values[k - 1] + f * (values[k] - values[k - 1])


@dataclass(frozen=True)
class Scenario:
    """A parsed, validated scenario.

    Attributes
    ----------
    load : Profile
        Disturbance torque added to the brake, N·m (≥ 0).
    ambient : Profile or None
        Bench temperature, °C; None keeps the parameter set's ambient.
    resonance_offset_hz : float
        Shift of both vibrators' resonance frequencies, Hz.
    initial_temp_c : float or None
        Vibrators' temperature at start, °C; None: the ambient.
    """

    load: Profile = Profile((), ())
    ambient: Profile | None = None
    resonance_offset_hz: float = 0.0
    initial_temp_c: float | None = None

    def apply(self, params: Params) -> Params:
        """The parameter set with the scenario's start conditions applied."""
        if self.resonance_offset_hz == 0.0:
            return params
        plant = params.plant
        stator = dataclasses.replace(
            plant.stator, resonance_hz=plant.stator.resonance_hz + self.resonance_offset_hz
        )
        rotor = dataclasses.replace(
            plant.rotor, resonance_hz=plant.rotor.resonance_hz + self.resonance_offset_hz
        )
        return dataclasses.replace(
            params, plant=dataclasses.replace(plant, stator=stator, rotor=rotor)
        )


def _number(where: str, raw: Any, low: float, high: float) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float):
        raise ParameterError(f"{where}: expected a finite number, got {shown(raw)}")
    value = finite_float(where, raw)
    if not low <= value <= high:
        raise ParameterError(f"{where}: {value:g} is outside {low:g}..{high:g}")
    return value


def _profile(name: str, rows: Any, key: str, low: float, high: float) -> Profile:
    if not isinstance(rows, list) or not all(isinstance(r, Mapping) for r in rows):
        raise ParameterError(f"{name}: expected an array of tables ([[{name}]])")
    if len(rows) > MAX_BREAKPOINTS:
        raise ParameterError(f"{name}: {len(rows)} breakpoints (at most {MAX_BREAKPOINTS})")
    times: list[float] = []
    values: list[float] = []
    for i, row in enumerate(rows):
        where = f"{name}[{i}]"
        unknown = set(row) - {"t", key}
        if unknown:
            raise ParameterError(f"{where}: unknown key {shown(sorted(unknown)[0])}")
        for field in ("t", key):
            if field not in row:
                raise ParameterError(f"{where}.{field}: missing")
        t = _number(f"{where}.t", row["t"], 0.0, 1e7)
        if times and t <= times[-1]:
            raise ParameterError(f"{where}.t: times must increase, {t:g} after {times[-1]:g}")
        times.append(t)
        values.append(_number(f"{where}.{key}", row[key], low, high))
    return Profile(tuple(times), tuple(values))


def from_mapping(data: Mapping[str, Any]) -> Scenario:
    """Validate a scenario mapping (as read from TOML)."""
    unknown = set(data) - {"start", "load", "ambient"}
    if unknown:
        raise ParameterError(f"{sorted(unknown)[0]}: unknown scenario table")
    start = data.get("start", {})
    if not isinstance(start, Mapping):
        raise ParameterError("start: expected a table")
    bad = set(start) - {"resonance_offset_hz", "initial_temp_c"}
    if bad:
        raise ParameterError(f"start.{sorted(bad)[0]}: unknown key")
    offset = _number(
        "start.resonance_offset_hz", start.get("resonance_offset_hz", 0.0), -5000.0, 5000.0
    )
    initial = (
        _number("start.initial_temp_c", start["initial_temp_c"], -40.0, 150.0)
        if "initial_temp_c" in start
        else None
    )
    load = _profile("load", data.get("load", []), "torque_nm", 0.0, 2.0)
    ambient = (
        _profile("ambient", data["ambient"], "temp_c", -40.0, 100.0) if "ambient" in data else None
    )
    return Scenario(load=load, ambient=ambient, resonance_offset_hz=offset, initial_temp_c=initial)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario file (one-line ParameterError on any problem)."""
    return from_mapping(read_toml(Path(path), "scenario file"))


def write_scenario(
    path: Path,
    *,
    load: Sequence[tuple[float, float]] = (),
    ambient: Sequence[tuple[float, float]] = (),
    resonance_offset_hz: float = 0.0,
    initial_temp_c: float | None = None,
) -> Path:
    """Write a scenario file from breakpoints ``(t, value)``; returns ``path``."""
    lines = ["[start]", f"resonance_offset_hz = {float(resonance_offset_hz)!r}"]
    if initial_temp_c is not None:
        lines.append(f"initial_temp_c = {float(initial_temp_c)!r}")
    lines.append("")
    for t, torque in load:
        lines += ["[[load]]", f"t = {float(t)!r}", f"torque_nm = {float(torque)!r}", ""]
    for t, temp in ambient:
        lines += ["[[ambient]]", f"t = {float(t)!r}", f"temp_c = {float(temp)!r}", ""]
    path.write_text("\n".join(lines), encoding="utf-8")
    from_mapping(read_toml(path))  # refuse to write what could not be read back
    return path
