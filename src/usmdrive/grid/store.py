"""The results file of a grid: CSV streamed row by row, readable for a resume.

Layout::

    # usmdrive-grid {"format": 1, "mode": "DUAL", ..., "axes": [...]}
    index,plant.contact.preload_n,freq_hz,torque_nm,phase_deg,speed_rpm,...
    17,130.0,47250.0,0.2,-61.18129156966342,33.71...,...

The first line identifies the grid (``pandas.read_csv(path, comment="#")`` skips it;
``numpy.genfromtxt(path, delimiter=",", names=True, skip_header=1)`` reads past it).
Rows come in the order points finish, keyed by their grid index and coordinates;
floats are written with ``repr`` so they read back exactly. Every row is flushed as it
is written (a killed process keeps it) and the file is fsynced at least once a second
while rows are pending and when it is closed. A row cut short by a kill is dropped
when the file is resumed.
"""

from __future__ import annotations

import json
import os
import threading
from pathlib import Path
from typing import Any, TextIO

from usmdrive.errors import UsageError
from usmdrive.grid.point import RESULT_COLUMNS, GridResult
from usmdrive.grid.spec import GridSpec

MAGIC = "# usmdrive-grid "
#: longest time a written row waits for its fsync, s
FSYNC_INTERVAL_S = 1.0


def columns(spec: GridSpec) -> tuple[str, ...]:
    """Every column of a results row of ``spec``."""
    extra = () if "phase_deg" in spec.columns else ("phase_deg",)
    return (*spec.columns, *extra, *RESULT_COLUMNS)


def format_value(value: float | int) -> str:
    """Text of one value: integers plainly, floats exactly (``repr``)."""
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


def format_row(spec: GridSpec, result: GridResult) -> str:
    """One CSV line (with its newline) for ``result``."""
    cells: list[float | int] = [result.index, *result.coords]
    if "phase_deg" not in spec.columns:
        cells.append(result.phase_deg)
    cells.extend(result.values())
    return ",".join(format_value(c) for c in cells) + "\n"


def _header(spec: GridSpec) -> str:
    return MAGIC + json.dumps(spec.meta(), sort_keys=True) + "\n" + ",".join(columns(spec)) + "\n"


def _coords_at(spec: GridSpec, index: int) -> tuple[float | int, ...]:
    """The axis values of grid point ``index`` (row-major, last axis fastest)."""
    out = []
    for axis in reversed(spec.axes):
        index, k = divmod(index, len(axis.values))
        out.append(axis.values[k])
    return tuple(reversed(out))


def _differences(found: dict[str, Any], wanted: dict[str, Any]) -> str:
    keys = sorted(set(found) | set(wanted))
    return ", ".join(k for k in keys if found.get(k) != wanted.get(k))


def read_done(path: Path, spec: GridSpec) -> frozenset[int]:
    """Indices of the points already in results file ``path`` of grid ``spec``.

    A last row cut short (no newline) is removed from the file. Raises
    :class:`~usmdrive.errors.UsageError` when the file belongs to another grid.
    """
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        return frozenset()
    except (OSError, UnicodeDecodeError) as exc:
        raise UsageError(f"--resume: cannot read {path}: {exc}") from exc
    complete = text[: text.rfind("\n") + 1]
    if complete != text:
        with open(path, "r+b") as fh:  # drop the row a kill cut short
            fh.truncate(len(complete.encode("utf-8")))
    lines = complete.splitlines()
    if len(lines) < 2:
        return frozenset()  # not even a header: nothing recorded
    if not lines[0].startswith(MAGIC):
        raise UsageError(f"--resume: {path} is not a usmdrive grid results file")
    try:
        found = json.loads(lines[0][len(MAGIC):])
    except json.JSONDecodeError as exc:
        raise UsageError(f"--resume: {path}: unreadable grid header ({exc})") from exc
    wanted = json.loads(json.dumps(spec.meta(), sort_keys=True))
    if found != wanted:
        raise UsageError(f"--resume: {path} was written for another grid "
                         f"(differs in: {_differences(found, wanted)})")
    if lines[1].split(",") != list(columns(spec)):
        raise UsageError(f"--resume: {path}: columns differ from this grid's")
    done = set()
    n_axes = len(spec.axes)
    for lineno, line in enumerate(lines[2:], start=3):
        cells = line.split(",")
        try:
            index = int(cells[0])
            coords = tuple(float(c) for c in cells[1 : 1 + n_axes])
        except (ValueError, IndexError):
            raise UsageError(f"--resume: {path}:{lineno}: not a results row") from None
        if len(cells) != len(columns(spec)) or not 0 <= index < spec.size:
            raise UsageError(f"--resume: {path}:{lineno}: not a row of this grid")
        expected = tuple(float(c) for c in _coords_at(spec, index))
        if coords != expected:
            raise UsageError(f"--resume: {path}:{lineno}: point {index} has coordinates "
                             f"{coords}, this grid has {expected} there")
        done.add(index)
    return frozenset(done)


def read_rows(path: Path) -> list[dict[str, float]]:
    """Rows of a results file as mappings column -> value (floats; index as float)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    names = lines[1].split(",")
    return [dict(zip(names, (float(c) for c in ln.split(",")), strict=True))
            for ln in lines[2:] if ln]


class ResultsWriter:
    """Appends rows to a results file, flushing each and fsyncing at least every second.

    Parameters
    ----------
    path : Path
        The results file.
    spec : GridSpec
        Its grid.
    append : bool
        Continue an existing file (its header already checked by :func:`read_done`);
        otherwise the file is created or emptied and the header written.
    """

    def __init__(self, path: Path, spec: GridSpec, append: bool) -> None:
        self.spec = spec
        fresh = not append or not path.exists() or path.stat().st_size == 0 \
            or len(path.read_text(encoding="utf-8").splitlines()) < 2
        self._fh: TextIO = open(path, "w" if fresh else "a", encoding="utf-8")  # noqa: SIM115
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = threading.Event()
        if fresh:
            self._write(_header(spec))
        self._syncer = threading.Thread(target=self._sync_loop, name="grid-fsync", daemon=True)
        self._syncer.start()

    def _write(self, text: str) -> None:
        with self._lock:
            self._fh.write(text)
            self._fh.flush()  # a killed process keeps every row written
            self._dirty = True

    def _sync(self) -> None:
        with self._lock:
            if self._dirty and not self._fh.closed:
                os.fsync(self._fh.fileno())
                self._dirty = False

    def _sync_loop(self) -> None:
        while not self._closed.wait(FSYNC_INTERVAL_S):
            self._sync()

    def write(self, result: GridResult) -> None:
        """Append the row of ``result``."""
        self._write(format_row(self.spec, result))

    def close(self) -> None:
        """Flush, fsync and close."""
        self._closed.set()
        self._syncer.join()
        self._sync()
        with self._lock:
            self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

