"""The telemetry log of a serve session: commands and measurements, as CSV.

Rows are written as they happen and the file is flushed at least every
:data:`FLUSH_S` wall seconds (the serve loop asks for it by the wall clock, whatever
the simulation's clock, host idle or not) and on close, so a Ctrl-C or SIGTERM loses
nothing and a hard kill at most the last half second.

The file is created mode 0600 (it records everything the host sent), only once the
server is up. Host text that a spreadsheet would take for a formula (a cell starting
with ``=``, ``+``, ``-``, ``@``, TAB or CR, after any blanks) is stored with a leading
``'``; the numeric columns are written by the log itself and stay numbers.

The log's growth is bounded whatever the host does: at most :data:`ROWS_PER_S` rows
per wall second on average, in bursts of up to :data:`ROW_BURST` (a host flooding
commands or garbage would otherwise write a row per line, as fast as it can send).
Rows past the budget are not written but counted. Once the budget has run out the log
stays shut until a quarter of the burst has been saved up again (a gap of at least
half a second at the default rate), and the first row after the gap is preceded by one
``skipped`` row saying how many were left out; :meth:`TelemetryLog.close` writes a last
``skipped`` row and the final measurement whatever the budget.

A write that fails (a full filesystem, the file size limit) stops the log: the file is
cut back to its last whole row, so it stays a valid CSV, ``on_failure`` is told once,
and every row from then on is counted in :attr:`TelemetryLog.not_written`; the session
goes on.

The engine thread samples while the thread serving the host records its commands and
flushes: every public method of the log runs under the log's own lock.
"""

from __future__ import annotations

import csv
import functools
import io
import os
import stat
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

from usmdrive.errors import UsageError

_R = TypeVar("_R")

#: wall seconds between flushes at most
FLUSH_S = 0.5
#: rows held in memory before they are written whatever the time, bytes
FLUSH_BYTES = 64 * 1024
#: simulated seconds between measurement rows
SAMPLE_S = 0.1
#: sustained rows per wall second at most (commands and measurements together)
ROWS_PER_S = 500.0
#: rows that may be written at once after a quiet spell
ROW_BURST = 2000
#: longest text kept of a command line, characters (the framer already limits lines)
MAX_DETAIL = 256
#: first characters that make a spreadsheet evaluate a cell (OWASP's CSV injection list)
FORMULA_STARTS = ("=", "+", "-", "@", "\t", "\r")
COLUMNS = (
    "wall_s",
    "sim_s",
    "event",
    "detail",
    "speed_rpm",
    "torque_nm",
    "power_w",
    "current_stat_a",
    "current_rot_a",
    "freq_hz",
    "output_vpp",
)


class RowBudget:
    """A token bucket of log rows: ``rate`` per second, at most ``burst`` saved up.

    Parameters
    ----------
    rate : float
        Rows per second, > 0.
    burst : int
        Bucket depth, rows, ≥ 1.
    now : float
        Current time, s (any monotonic clock).
    """

    def __init__(self, rate: float, burst: int, now: float) -> None:
        if rate <= 0 or burst < 1:
            raise ValueError("rate and burst must be positive")
        self._rate = rate
        self._burst = float(burst)
        self._tokens = float(burst)
        self._stamp = now

    def available(self, now: float) -> float:
        """Rows the budget holds at time ``now`` (s)."""
        if now > self._stamp:
            self._tokens = min(self._burst, self._tokens + (now - self._stamp) * self._rate)
            self._stamp = now
        return self._tokens

    def take(self, now: float, rows: int = 1) -> bool:
        """Spend ``rows`` rows if the budget allows them all at time ``now`` (s)."""
        if self.available(now) < rows:
            return False
        self._tokens -= rows
        return True


def neutralised(text: str) -> str:
    """Host text as a cell no spreadsheet evaluates.

    A cell whose first character other than spaces is in :data:`FORMULA_STARTS` gets
    a leading ``'`` (what a spreadsheet user types to enter text that looks like a
    formula); any other text is returned unchanged.
    """
    first = text.lstrip(" ")[:1]
    return "'" + text if first and first in FORMULA_STARTS else text


def _locked(method: Callable[..., _R]) -> Callable[..., _R]:
    """Run ``method`` under its log's lock."""

    @functools.wraps(method)
    def locked(self: TelemetryLog, *args: object, **kwargs: object) -> _R:
        with self._lock:
            return method(self, *args, **kwargs)

    return locked


class TelemetryLog:
    """CSV log of one session.

    Parameters
    ----------
    path : Path
        File to create, mode 0600; an existing path is refused (nothing recorded is
        overwritten, no link is followed).
    rows_per_s : float
        Sustained row budget, rows per wall second.
    row_burst : int
        Rows that may go at once.
    clock : callable
        Wall clock, s (monotonic); for tests.
    on_failure : callable, optional
        Told once, with a one-line message, when a write fails and the log stops.

    Attributes
    ----------
    rows : int
        Rows written or queued for writing, header excluded (after :meth:`close`, the
        rows in the file).
    offered : int
        Command and measurement rows offered to the log (``skipped`` rows not counted).
    skipped : int
        Rows left out by the row budget.
    not_written : int
        Rows lost to a failed write (the log's budget had let them through).
    failure : str or None
        Why the log stopped, once a write failed.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        rows_per_s: float = ROWS_PER_S,
        row_burst: int = ROW_BURST,
        clock: Callable[[], float] = time.monotonic,
        on_failure: Callable[[str], None] | None = None,
    ) -> None:
        self.path = Path(path)
        self._lock = threading.RLock()
        self._clock = clock
        self._on_failure = on_failure
        flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW | os.O_CLOEXEC
        try:
            self._fd = os.open(self.path, flags, 0o600)
        except FileExistsError:
            raise UsageError(f"--log {self.path}: file exists; not overwriting it") from None
        except OSError as exc:
            raise UsageError(f"--log {self.path}: cannot create it ({exc.strerror})") from None
        self._identity = os.fstat(self._fd)
        self._text = io.StringIO()
        self._csv = csv.writer(self._text)
        #: formatted rows not yet written, each with whether it is a command or
        #: measurement row (not the header or a ``skipped`` row)
        self._pending: list[tuple[bytes, bool]] = []
        self._pending_bytes = 0
        self._size = 0  # bytes of whole rows in the file
        self.rows = 0
        self.offered = 0
        self.skipped = 0
        self.not_written = 0
        self.failure: str | None = None
        self._unreported = 0  # skipped rows not yet announced by a ``skipped`` row
        self._resume_rows = max(1, row_burst // 4)
        self._t0 = clock()
        self._last_flush = self._t0
        self._next_sample = 0.0
        self._budget = RowBudget(rows_per_s, row_burst, self._t0)
        self._last_sim_s = 0.0
        self._queue(COLUMNS, data=False, counted=False)
        self.flush()

    def _wall(self, now: float) -> str:
        return f"{now - self._t0:.6f}"

    def _queue(
        self, row: tuple[object, ...] | list[object], *, data: bool, counted: bool = True
    ) -> None:
        if self.failure is not None:
            self.not_written += data
            return
        self._csv.writerow(row)
        line = self._text.getvalue().encode("ascii", "replace")
        self._text.seek(0)
        self._text.truncate()
        self._pending.append((line, data))
        self._pending_bytes += len(line)
        self.rows += counted

    def _emit(self, row: list[object], now: float, *, data: bool = True) -> None:
        self._queue(row, data=data)
        if now - self._last_flush >= FLUSH_S or self._pending_bytes >= FLUSH_BYTES:
            self.flush()

    def _report_skipped(self, now: float) -> None:
        if self._unreported:
            self._emit(
                [
                    self._wall(now),
                    f"{self._last_sim_s:.6f}",
                    "skipped",
                    f"{self._unreported} rows over the log rate",
                ]
                + [""] * 7,
                now,
                data=False,
            )
            self._unreported = 0

    def _admit(self, now: float) -> bool:
        """Whether the budget lets one more row in (and its gap's announcement)."""
        if not self._unreported:
            return self._budget.take(now)
        # In a gap: shut until a quarter burst is back, so a sustained flood gives one
        # ``skipped`` row per gap, not one per row let through.
        if self._budget.available(now) < self._resume_rows + 1:
            return False
        return self._budget.take(now, 2)

    def _write(self, row: list[object], *, force: bool = False) -> None:
        now = self._clock()
        self.offered += 1
        if not force and not self._admit(now):
            self.skipped += 1
            self._unreported += 1
            return
        self._report_skipped(now)
        self._emit(row, now)

    @_locked
    def command(self, sim_s: float, line: str) -> None:
        """One line the host sent (printable text, as received; formulas neutralised)."""
        self._last_sim_s = sim_s
        self._write(
            [self._wall(self._clock()), f"{sim_s:.6f}", "cmd", neutralised(line[:MAX_DETAIL])]
            + [""] * 7
        )

    @_locked
    def sample(self, sim_s: float, values: tuple[float, ...], force: bool = False) -> None:
        """A measurement row, at most every :data:`SAMPLE_S` of simulated time.

        ``force`` writes it now whatever the sample spacing and the row budget.
        """
        self._last_sim_s = sim_s
        if not force and sim_s + 1e-12 < self._next_sample:
            return
        self._next_sample = sim_s + SAMPLE_S
        self._write(
            [self._wall(self._clock()), f"{sim_s:.6f}", "meas", ""] + [f"{v:.6g}" for v in values],
            force=force,
        )

    @_locked
    def flush_due(self) -> float:
        """Flush if :data:`FLUSH_S` has passed since the last flush; returns the wall
        seconds until the next one is due (for the serve loop's timer)."""
        now = self._clock()
        if now - self._last_flush >= FLUSH_S:
            self.flush()
            return FLUSH_S
        return FLUSH_S - (now - self._last_flush)

    @_locked
    def flush(self) -> None:
        """Write the rows queued so far, whole rows only; a failure stops the log."""
        self._last_flush = self._clock()
        if not self._pending or self.failure is not None:
            return
        block = b"".join(line for line, _ in self._pending)
        done = 0
        try:
            while done < len(block):
                done += os.write(self._fd, block[done:])
        except OSError as exc:
            self._fail(block, done, exc)
            return
        self._size += len(block)
        self._clear_pending()

    def _clear_pending(self) -> None:
        self._pending.clear()
        self._pending_bytes = 0

    def _fail(self, block: bytes, done: int, exc: OSError) -> None:
        """Keep the whole rows of a write cut short by ``exc``; stop the log."""
        header = self._size == 0  # the header is the first row queued, never counted
        whole = end = 0
        for line, _ in self._pending:
            if end + len(line) > done:
                break
            end += len(line)
            whole += 1
        lost = self._pending[whole:]
        lost_rows = len(lost) - (header and whole == 0)
        lost_data = sum(data for _, data in lost)
        try:
            os.ftruncate(self._fd, self._size + end)  # a partial row would break the CSV
            os.lseek(self._fd, self._size + end, os.SEEK_SET)
        except OSError:
            pass  # the file is as the kernel left it; the failure is reported anyway
        self._size += end
        self.rows -= lost_rows
        self.not_written += lost_data
        self._clear_pending()
        self.failure = exc.strerror or str(exc)
        if self._on_failure is not None:
            self._on_failure(
                f"--log {self.path}: write failed ({self.failure}); the log stops here "
                f"with {self.rows} whole rows, rows from now on are counted, not written"
            )

    @_locked
    def summary(self) -> str:
        """One line of figures: rows offered, written, left out by the budget, and not
        written after a failure."""
        text = (
            f"log {self.path}: {self.offered} rows offered, {self.rows} rows written, "
            f"{self.skipped} left out by the row budget"
        )
        if self.failure is not None:
            text += f", {self.not_written} not written after the write failed ({self.failure})"
        return text

    @_locked
    def discard_if_unused(self) -> bool:
        """If no row was recorded yet (a start that failed after creating the file),
        close the log and remove the file if it is still the one this log made.

        Returns
        -------
        bool
            Whether the log was discarded (closed); False leaves it open.
        """
        if self.rows or self._fd < 0:
            return False
        try:
            now = os.lstat(self.path)
            if (
                stat.S_ISREG(now.st_mode)
                and now.st_ino == self._identity.st_ino
                and now.st_dev == self._identity.st_dev
            ):
                os.unlink(self.path)
        except OSError:
            pass  # gone already, or not ours to remove
        os.close(self._fd)
        self._fd = -1
        return True

    @_locked
    def close(self) -> None:
        """Announce rows left out, flush and close; idempotent."""
        if self._fd >= 0:
            self._report_skipped(self._clock())
            self.flush()
            os.close(self._fd)
            self._fd = -1
