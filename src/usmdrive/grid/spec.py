"""A grid of operating points over drive settings and plant parameters.

A grid is the Cartesian product of its axes: drive settings (frequency, phase, drive
amplitude, load torque) and any parameter of the set (``plant.contact.preload_n``,
``power.network.turns_ratio``, …). Each point is run on its own, from rest (see
:mod:`usmdrive.grid.point`), so the points can be computed in any order, by any
executor, and skipped on a resume. Parameter values are checked against the schema of
:mod:`usmdrive.params` (ranges, types and the cross-field checks) before anything runs.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
import itertools
import json
import math
import typing
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from usmdrive import params as params_mod
from usmdrive.errors import ParameterError, UsageError
from usmdrive.modes import Direction, Mode
from usmdrive.params import Params
from usmdrive.params.schema import merge
from usmdrive.plant import Motor
from usmdrive.plant.phasing import best_phase_deg
from usmdrive.sweep import DriveKind, Settings, check_setting, parse_values

#: grid file format version written in the header line
FORMAT_VERSION = 1
#: drive settings that can be axes: option name -> (column, default)
SETTING_AXES: dict[str, tuple[str, float | None]] = {
    "freq": ("freq_hz", 47500.0),
    "phase": ("phase_deg", None),  # None: the motor's best phase in dual modes, else 0
    "volt": ("vpp", 300.0),
    "torque": ("torque_nm", 0.0),
}
#: the sections at the top of the parameter set
TOP_SECTIONS = tuple(f.name for f in dataclasses.fields(Params))
#: at most this many points in one grid
MAX_POINTS = 1_000_000


@dataclass(frozen=True)
class Axis:
    """One axis of a grid.

    Attributes
    ----------
    name : str
        Column name: ``freq_hz``, ``phase_deg``, ``vpp`` or ``torque_nm`` for a drive
        setting, the dotted parameter name (``plant.contact.preload_n``) otherwise.
    values : tuple of float or int
        The values, in the order given (int for integer parameters).
    """

    name: str
    values: tuple[float | int, ...]

    @property
    def is_param(self) -> bool:
        """Whether the axis is a parameter of the set (not a drive setting)."""
        return "." in self.name


@dataclass(frozen=True)
class GridTask:
    """One point of a grid, self-contained: what a worker needs to compute it.

    Attributes
    ----------
    index : int
        Position in the grid (row-major over the axes, the last fastest).
    coords : tuple of float or int
        The point's value on each axis.
    params : Params
        The parameter set with this point's parameter values.
    settings : Settings
        The drive setting (phase resolved).
    drive : DriveKind
        What makes the voltages.
    """

    index: int
    coords: tuple[float | int, ...]
    params: Params
    settings: Settings
    drive: DriveKind


def resolve_param_name(name: str) -> str:
    """Full dotted name of a parameter: ``contact.preload_n`` means ``plant.contact.preload_n``."""
    name = name.strip()
    if not name or any(not part.isidentifier() for part in name.split(".")):
        raise UsageError(f"--param: {name!r} is not a dotted parameter name (SECTION.NAME)")
    if name.split(".")[0] not in TOP_SECTIONS:
        name = f"plant.{name}"
    return name


def _param_type(name: str) -> Any:
    """The schema type of dotted parameter ``name`` (refusing unknown names and sections)."""
    cls: Any = Params
    parts = name.split(".")
    for i, part in enumerate(parts):
        hints = typing.get_type_hints(cls) if dataclasses.is_dataclass(cls) else {}
        if part not in hints:
            where = ".".join(parts[: i + 1])
            raise UsageError(f"--param {name}: unknown parameter {where!r} "
                             "(see 'usmdrive params' for the names)")
        cls = hints[part]
    if dataclasses.is_dataclass(cls):
        raise UsageError(f"--param {name}: is a section, not a parameter")
    return cls


def _typed_values(name: str, values: Sequence[float]) -> tuple[float | int, ...]:
    """Values converted to the parameter's type; enums and strings are refused."""
    tp = _param_type(name)
    if tp is int:
        out: list[float | int] = []
        for v in values:
            if v != math.floor(v):
                raise UsageError(f"--param {name}: takes whole numbers, got {v:g}")
            out.append(int(v))
        return tuple(out)
    if tp is float:
        return tuple(float(v) for v in values)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        raise UsageError(f"--param {name}: is a choice ({', '.join(m.value for m in tp)}), "
                         "not a number; set it in a --params file")
    raise UsageError(f"--param {name}: is not a numeric parameter")


def parse_param(text: str) -> Axis:
    """Parse ``SECTION.NAME=RANGE`` (RANGE as :func:`usmdrive.sweep.parse_values`)."""
    if "=" not in text:
        raise UsageError(f"--param: expected SECTION.NAME=RANGE, got {text!r}")
    raw_name, raw_values = text.split("=", 1)
    name = resolve_param_name(raw_name)
    values = parse_values(raw_values, f"param {name}")
    return Axis(name, _typed_values(name, values))


def _nested(name: str, value: float | int) -> dict[str, Any]:
    """``{"plant": {"contact": {"preload_n": value}}}`` for ``plant.contact.preload_n``."""
    out: dict[str, Any] = {}
    node = out
    parts = name.split(".")
    for part in parts[:-1]:
        node = node.setdefault(part, {})
    node[parts[-1]] = value
    return out


def _overlay(base: Mapping[str, Any], names: Sequence[str],
             values: Sequence[float | int]) -> Params:
    """The parameter set ``base`` with each of ``names`` set to its value, validated."""
    merged: Mapping[str, Any] = base
    for name, value in zip(names, values, strict=True):
        merged = merge(merged, _nested(name, value))
    try:
        return params_mod.from_dict(dict(merged))
    except ParameterError as exc:
        shown = ", ".join(f"{n}={v:g}" for n, v in zip(names, values, strict=True))
        raise UsageError(f"--param {shown}: {exc}") from exc


def _digest(mapping: Mapping[str, Any]) -> str:
    text = json.dumps(mapping, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class GridSpec:
    """A grid: fixed drive settings, axes and the base parameter set.

    Attributes
    ----------
    mode : Mode
        Operating mode of every point.
    direction : Direction
        FWD or REV.
    drive : DriveKind
        Power chain or ideal sinusoids.
    axes : tuple of Axis
        The axes, outermost first; the last varies fastest.
    fixed : dict
        Drive settings that are not axes, by column name (``phase_deg`` None: best phase).
    base : Params
        The parameter set the parameter axes are overlaid on.
    """

    mode: Mode
    direction: Direction
    drive: DriveKind
    axes: tuple[Axis, ...]
    fixed: Mapping[str, float | None]
    base: Params

    def __post_init__(self) -> None:
        names = [a.name for a in self.axes]
        if len(set(names)) != len(names):
            raise UsageError(f"grid: an axis is given twice ({', '.join(names)})")
        if not self.axes:
            raise UsageError("grid: give at least one axis (--freq, --torque, --param, ...)")
        if self.size > MAX_POINTS:
            raise UsageError(f"grid: {self.size} points is too many (at most {MAX_POINTS})")
        if self.drive is DriveKind.IDEAL:
            for a in self.axes:
                if a.is_param and not a.name.startswith("plant."):
                    raise UsageError(f"--param {a.name}: has no effect with --drive ideal "
                                     "(only the plant runs)")
        self._check_params()

    @property
    def size(self) -> int:
        """Number of points."""
        return math.prod(len(a.values) for a in self.axes)

    @property
    def columns(self) -> tuple[str, ...]:
        """Key columns of a row: the index, then one per axis."""
        return ("index", *(a.name for a in self.axes))

    def _param_axes(self) -> list[Axis]:
        return [a for a in self.axes if a.is_param]

    def _check_params(self) -> None:
        base = params_mod.to_mapping(self.base)
        axes = self._param_axes()
        for a in axes:  # each value alone first: the clearest message names one value
            for v in a.values:
                _overlay(base, [a.name], [v])
        for combo in itertools.product(*(a.values for a in axes)):
            _overlay(base, [a.name for a in axes], combo)

    def meta(self) -> dict[str, Any]:
        """What identifies the grid: written in a results file's header, compared on resume."""
        return {
            "format": FORMAT_VERSION,
            "mode": self.mode.value,
            "direction": self.direction.value,
            "drive": self.drive.value,
            "fixed": dict(self.fixed),
            "axes": [[a.name, list(a.values)] for a in self.axes],
            "params_sha": _digest(params_mod.to_mapping(self.base)),
        }

    def tasks(self, skip: frozenset[int] = frozenset()) -> Iterator[GridTask]:
        """Every point not in ``skip`` (by index), in grid order."""
        base = params_mod.to_mapping(self.base)
        param_idx = [i for i, a in enumerate(self.axes) if a.is_param]
        param_names = [self.axes[i].name for i in param_idx]
        cache: dict[tuple[float | int, ...], tuple[Params, Motor]] = {}
        for index, coords in enumerate(itertools.product(*(a.values for a in self.axes))):
            if index in skip:
                continue
            pvals = tuple(coords[i] for i in param_idx)
            if pvals not in cache:
                p = _overlay(base, param_names, pvals) if pvals else self.base
                cache[pvals] = (p, Motor(p.plant))
            p, motor = cache[pvals]
            setting = dict(self.fixed)
            for a, c in zip(self.axes, coords, strict=True):
                if not a.is_param:
                    setting[a.name] = float(c)
            phase = setting["phase_deg"]
            if phase is None:
                phase = (best_phase_deg(motor, setting["freq_hz"])
                         if self.mode in (Mode.DUAL, Mode.DIFF) else 0.0)
            settings = Settings(self.mode, float(setting["freq_hz"]), float(setting["vpp"]),
                                float(phase), float(setting["torque_nm"]), self.direction)
            yield GridTask(index, tuple(coords), p, settings, self.drive)


def build(
    base: Params,
    mode: Mode,
    *,
    direction: Direction = Direction.FWD,
    drive: DriveKind = DriveKind.CHAIN,
    settings: Mapping[str, str | None] | None = None,
    param_axes: Sequence[str] = (),
) -> GridSpec:
    """A grid from command-line texts.

    Parameters
    ----------
    base : Params
        Parameter set the parameter axes overlay.
    mode, direction, drive
        Fixed for every point.
    settings : mapping, optional
        ``freq``, ``phase``, ``volt``, ``torque`` -> value text (``start:stop:step`` or
        a comma list), or None to keep the default; a setting given is an axis, even
        with one value.
    param_axes : sequence of str
        ``SECTION.NAME=RANGE`` texts, outermost first.
    """
    settings = dict(settings or {})
    unknown = set(settings) - set(SETTING_AXES)
    if unknown:
        raise UsageError(f"grid: unknown setting(s) {', '.join(sorted(unknown))}")
    axes = [parse_param(t) for t in param_axes]
    fixed: dict[str, float | None] = {}
    for option, (column, default) in SETTING_AXES.items():
        text = settings.get(option)
        if text is None:
            fixed[column] = default
            continue
        values = parse_values(text, option)
        check_setting(option, values)
        axes.append(Axis(column, tuple(values)))
    return GridSpec(mode, direction, drive, tuple(axes), fixed, base)
