"""Declaring, loading and validating frozen parameter dataclasses.

Every physical parameter is a field made by :func:`param`, which records its unit,
its source (a publication, a stated assumption or a fit) and its admissible range.
Loading checks names, types and ranges and reports the first problem as a
:class:`~usmdrive.errors.ParameterError` naming the dotted key.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import os
import stat
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from usmdrive.errors import ParameterError

T = TypeVar("T")


def param(
    unit: str,
    source: str,
    doc: str,
    *,
    low: float | None = None,
    high: float | None = None,
    low_open: bool = False,
) -> Any:
    """Declare one parameter field.

    Parameters
    ----------
    unit : str
        SI unit of the value ("1" for dimensionless).
    source : str
        Where the value comes from: a publication, ``"assumed: …"`` or ``"fit: …"``.
    doc : str
        What the parameter is, in one sentence.
    low, high : float, optional
        Admissible closed range; ``low_open`` makes the lower bound exclusive.
    """
    return dataclasses.field(
        metadata={
            "unit": unit,
            "source": source,
            "doc": doc,
            "low": low,
            "high": high,
            "low_open": low_open,
        }
    )


#: longest rendering of a refused value in a message, characters
SHOWN_CHARS = 60


def shown(raw: object) -> str:
    """A refused value for a one-line message: its repr, cut to :data:`SHOWN_CHARS`."""
    try:
        text = repr(raw)
    except (RecursionError, ValueError):  # a deep list; an int beyond str()'s digits
        text = f"<{type(raw).__name__}>"
    return text if len(text) <= SHOWN_CHARS else text[: SHOWN_CHARS - 3] + "..."


def finite_float(key: str, raw: int | float) -> float:
    """``raw`` (an int or a float read from TOML) as a finite float.

    Raises
    ------
    ParameterError
        ``raw`` is NaN, infinite, or an integer beyond any float (a 400-digit one).
    """
    try:
        value = float(raw)
    except OverflowError:
        digits = int(abs(raw).bit_length() * math.log10(2)) + 1
        raise ParameterError(
            f"{key}: out of range, got an integer of about {digits} digits"
        ) from None
    if not math.isfinite(value):
        raise ParameterError(f"{key}: must be a finite number, got {value!r}")
    return value


def _check_range(key: str, value: float, meta: Mapping[str, Any]) -> None:
    low, high = meta.get("low"), meta.get("high")
    if low is not None:
        if meta.get("low_open") and value <= low:
            raise ParameterError(f"{key}: must be > {low} {meta['unit']}, got {value}")
        if value < low:
            raise ParameterError(f"{key}: must be >= {low} {meta['unit']}, got {value}")
    if high is not None and value > high:
        raise ParameterError(f"{key}: must be <= {high} {meta['unit']}, got {value}")


def _convert(key: str, tp: Any, raw: Any, meta: Mapping[str, Any]) -> Any:
    if dataclasses.is_dataclass(tp):
        if not isinstance(raw, Mapping):
            raise ParameterError(f"{key}: expected a table, got {type(raw).__name__}")
        return from_mapping(tp, raw, prefix=key)
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        allowed = [m.value for m in tp]
        if raw not in allowed:
            raise ParameterError(f"{key}: must be one of {allowed}, got {shown(raw)}")
        return tp(raw)
    if tp is bool:
        if not isinstance(raw, bool):
            raise ParameterError(f"{key}: expected true or false, got {shown(raw)}")
        return raw
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise ParameterError(f"{key}: expected an integer, got {shown(raw)}")
        _check_range(key, finite_float(key, raw), meta)
        return raw
    if tp is float:
        if isinstance(raw, bool) or not isinstance(raw, int | float):
            raise ParameterError(f"{key}: expected a number, got {shown(raw)}")
        value = finite_float(key, raw)
        _check_range(key, value, meta)
        return value
    if tp is str:
        if not isinstance(raw, str):
            raise ParameterError(f"{key}: expected a string, got {shown(raw)}")
        return raw
    raise ParameterError(f"{key}: unsupported parameter type {tp!r}")  # pragma: no cover


def _field_types(cls: type) -> dict[str, Any]:
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        if isinstance(tp, types.UnionType):  # pragma: no cover - not used by the schema
            raise TypeError(f"{cls.__name__}.{f.name}: unions are not parameters")
        out[f.name] = tp
    return out


def from_mapping(cls: type[T], values: Mapping[str, Any], prefix: str = "") -> T:
    """Build dataclass ``cls`` from a complete nested mapping, validating every field."""
    assert dataclasses.is_dataclass(cls)
    known = _field_types(cls)
    for name in values:
        if name not in known:
            where = f"{prefix}.{name}" if prefix else name
            raise ParameterError(f"{where}: unknown parameter")
    kwargs = {}
    for f in dataclasses.fields(cls):
        key = f"{prefix}.{f.name}" if prefix else f.name
        if f.name not in values:
            raise ParameterError(f"{key}: missing")
        kwargs[f.name] = _convert(key, known[f.name], values[f.name], f.metadata)
    obj = cls(**kwargs)
    check = getattr(obj, "validate", None)
    if callable(check):
        check()
    return obj


def to_mapping(obj: Any) -> dict[str, Any]:
    """Nested plain mapping of a parameter dataclass (enums by value)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            out[f.name] = to_mapping(value)
        elif isinstance(value, enum.Enum):
            out[f.name] = value.value
        else:
            out[f.name] = value
    return out


def describe(obj: Any, prefix: str = "") -> list[dict[str, Any]]:
    """Every parameter as ``{"name", "value", "unit", "source", "doc"}`` rows, dotted names."""
    rows: list[dict[str, Any]] = []
    for f in dataclasses.fields(obj):
        key = f"{prefix}.{f.name}" if prefix else f.name
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            rows.extend(describe(value, key))
            continue
        if isinstance(value, enum.Enum):
            value = value.value
        rows.append(
            {
                "name": key,
                "value": value,
                "unit": f.metadata.get("unit", ""),
                "source": f.metadata.get("source", ""),
                "doc": f.metadata.get("doc", ""),
            }
        )
    return rows


def merge(base: Mapping[str, Any], override: Mapping[str, Any], prefix: str = "") -> dict:
    """Deep-merge ``override`` into ``base``; a table may not replace a value or vice versa."""
    out = dict(base)
    for name, value in override.items():
        key = f"{prefix}.{name}" if prefix else name
        if name not in base:
            raise ParameterError(f"{key}: unknown parameter")
        if isinstance(base[name], Mapping):
            if not isinstance(value, Mapping):
                raise ParameterError(f"{key}: expected a table, got {type(value).__name__}")
            out[name] = merge(base[name], value, key)
        else:
            if isinstance(value, Mapping):
                raise ParameterError(f"{key}: expected a value, got a table")
            out[name] = value
    return out


#: largest parameter or scenario file read, bytes (the published set is about 10 kB)
MAX_FILE_BYTES = 1 << 20

_FILE_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
)


def read_toml(path: Path, kind: str = "parameter file") -> dict[str, Any]:
    """Read a TOML file, turning every failure into a one-line ParameterError naming
    ``kind`` (what the file is for: parameter file, scenario file).

    Only a regular file of at most :data:`MAX_FILE_BYTES` is read: a FIFO, a device
    or a socket is refused without waiting on it.
    """
    text = _read_regular(path, kind)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: not valid TOML ({exc})") from None
    except RecursionError:
        raise ParameterError(
            f"{path}: not valid TOML (arrays or tables nested too deeply)"
        ) from None
    except ValueError:
        # int() refuses integers of more than sys.get_int_max_str_digits() digits
        raise ParameterError(f"{path}: not valid TOML (an integer too long to read)") from None


def _not_regular(path: Path, mode: int, kind: str) -> ParameterError:
    what = next((name for test, name in _FILE_KINDS if test(mode)), "not a regular file")
    return ParameterError(f"{path}: is {what}, not a {kind}")


def _read_regular(path: Path, kind: str) -> str:
    """The text of a regular file; a one-line ParameterError for anything else."""
    # O_NONBLOCK: opening a FIFO must not wait for a writer (it is refused below)
    flags = os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY | os.O_CLOEXEC
    try:
        fd = os.open(path, flags)
    except FileNotFoundError:
        raise ParameterError(f"{path}: no such {kind}") from None
    except PermissionError:
        raise ParameterError(f"{path}: permission denied") from None
    except OSError as exc:
        try:
            mode = os.stat(path).st_mode
        except OSError:
            mode = stat.S_IFREG
        if not stat.S_ISREG(mode):
            raise _not_regular(path, mode, kind) from None
        raise ParameterError(f"{path}: cannot be read ({exc.strerror})") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise _not_regular(path, info.st_mode, kind)
        chunks: list[bytes] = []
        size = 0
        while size <= MAX_FILE_BYTES:  # one byte past the limit tells a file too large
            chunk = os.read(fd, MAX_FILE_BYTES + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot be read ({exc.strerror})") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    if len(data) > MAX_FILE_BYTES:
        raise ParameterError(f"{path}: larger than {MAX_FILE_BYTES} bytes, not a {kind}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        raise ParameterError(f"{path}: not UTF-8 text") from None
