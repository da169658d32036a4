"""The telemetry log of a serve session: commands and measurements, as CSV.

Rows are written as they happen and the file is flushed at least every
:data:`FLUSH_S` wall seconds and on close, so a Ctrl-C or SIGTERM loses nothing and
a hard kill at most the last second.

The log's growth is bounded whatever the host does: at most :data:`ROWS_PER_S` rows
per wall second on average, in bursts of up to :data:`ROW_BURST` (a host flooding
commands or garbage would otherwise write a row per line, as fast as it can send).
Rows past the budget are not written but counted; the next row that fits is preceded
by one ``skipped`` row saying how many were left out, and :meth:`TelemetryLog.close`
writes a last ``skipped`` row and the final measurement whatever the budget.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from usmdrive.errors import UsageError

FLUSH_S = 0.5
#: simulated seconds between measurement rows
SAMPLE_S = 0.1
#: sustained rows per wall second at most (commands and measurements together)
ROWS_PER_S = 500.0
#: rows that may be written at once after a quiet spell
ROW_BURST = 2000
#: longest text kept of a command line, characters (the framer already limits lines)
MAX_DETAIL = 256
COLUMNS = (
    "wall_s", "sim_s", "event", "detail", "speed_rpm", "torque_nm", "power_w",
    "current_stat_a", "current_rot_a", "freq_hz", "output_vpp",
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

    def take(self, now: float, rows: int = 1) -> bool:
        """Spend ``rows`` rows if the budget allows them all at time ``now`` (s)."""
        if now > self._stamp:
            self._tokens = min(self._burst, self._tokens + (now - self._stamp) * self._rate)
            self._stamp = now
        if self._tokens < rows:
            return False
        self._tokens -= rows
        return True


class TelemetryLog:
    """CSV log of one session.

    Parameters
    ----------
    path : Path
        File to create; an existing file is refused (nothing recorded is overwritten).
    rows_per_s : float
        Sustained row budget, rows per wall second.
    row_burst : int
        Rows that may go at once.
    clock : callable
        Wall clock, s (monotonic); for tests.
    """

    def __init__(self, path: str | Path, *, rows_per_s: float = ROWS_PER_S,
                 row_burst: int = ROW_BURST,
                 clock: Callable[[], float] = time.monotonic) -> None:
        self.path = Path(path)
        self._clock = clock
        try:
            self._fh: TextIO = open(self.path, "x", newline="", encoding="ascii")  # noqa: SIM115
        except FileExistsError:
            raise UsageError(f"--log {self.path}: file exists; not overwriting it") from None
        except OSError as exc:
            raise UsageError(f"--log {self.path}: cannot create it ({exc.strerror})") from None
        self._csv = csv.writer(self._fh)
        self._csv.writerow(COLUMNS)
        self._t0 = clock()
        self._last_flush = self._t0
        self._next_sample = 0.0
        self._budget = RowBudget(rows_per_s, row_burst, self._t0)
        self._last_sim_s = 0.0
        #: rows written, header excluded
        self.rows = 0
        #: rows left out by the budget so far
        self.skipped = 0
        self._unreported = 0  # skipped rows not yet announced by a ``skipped`` row

    def _wall(self, now: float) -> str:
        return f"{now - self._t0:.6f}"

    def _emit(self, row: list[object], now: float) -> None:
        self._csv.writerow(row)
        self.rows += 1
        if now - self._last_flush >= FLUSH_S:
            self._fh.flush()
            self._last_flush = now

    def _report_skipped(self, now: float) -> None:
        if self._unreported:
            self._emit([self._wall(now), f"{self._last_sim_s:.6f}", "skipped",
                        f"{self._unreported} rows over the log rate"] + [""] * 7, now)
            self._unreported = 0

    def _write(self, row: list[object], *, force: bool = False) -> None:
        now = self._clock()
        # The announcement of a gap needs a row of budget too, then the row itself.
        if not force and not self._budget.take(now, 2 if self._unreported else 1):
            self.skipped += 1
            self._unreported += 1
            return
        self._report_skipped(now)
        self._emit(row, now)

    def command(self, sim_s: float, line: str) -> None:
        """One line the host sent (printable text, as received)."""
        self._last_sim_s = sim_s
        self._write([self._wall(self._clock()), f"{sim_s:.6f}", "cmd", line[:MAX_DETAIL]]
                    + [""] * 7)

    def sample(self, sim_s: float, values: tuple[float, ...], force: bool = False) -> None:
        """A measurement row, at most every :data:`SAMPLE_S` of simulated time.

        ``force`` writes it now whatever the sample spacing and the row budget.
        """
        self._last_sim_s = sim_s
        if not force and sim_s + 1e-12 < self._next_sample:
            return
        self._next_sample = sim_s + SAMPLE_S
        self._write([self._wall(self._clock()), f"{sim_s:.6f}", "meas", ""]
                    + [f"{v:.6g}" for v in values], force=force)

    def flush(self) -> None:
        self._fh.flush()

    def close(self) -> None:
        """Announce rows left out, flush and close; idempotent."""
        if not self._fh.closed:
            self._report_skipped(self._clock())
            self._fh.flush()
            self._fh.close()
