"""Running a grid: skip what a results file has, compute the rest, stream every row.

A stop request (Ctrl-C or SIGTERM while :func:`stop_on_signals` is active) is a flag:
no new point starts, the points running are finished and written, the file is
fsynced and :func:`run_grid` returns with ``interrupted`` set. A second Ctrl-C raises
KeyboardInterrupt at once (a millisecond later if it lands inside numba's frames:
:mod:`usmdrive.interrupts`); rows already written stay (each is flushed as written).
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import FrameType

from usmdrive import interrupts, jit
from usmdrive.grid.executors import (
    ExecutorKind,
    auto_batch,
    run_dask,
    run_inproc,
    run_pool,
)
from usmdrive.grid.point import GridResult
from usmdrive.grid.progress import progress_bar
from usmdrive.grid.spec import GridSpec
from usmdrive.grid.store import ResultsWriter, read_done
from usmdrive.sweep import DriveKind


@dataclass
class StopFlag:
    """A stop request, set from a signal handler or another thread."""

    event: threading.Event = field(default_factory=threading.Event)
    signum: int | None = None

    def __call__(self) -> bool:
        return self.event.is_set()

    def set(self, signum: int | None = None) -> None:
        self.signum = signum if self.signum is None else self.signum
        self.event.set()


@contextlib.contextmanager
def stop_on_signals(flag: StopFlag) -> Iterator[StopFlag]:
    """Turn SIGINT and SIGTERM into ``flag`` for the duration (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield flag
        return

    def handler(signum: int, frame: FrameType | None) -> None:
        if flag() and signum == signal.SIGINT:
            interrupts.raise_interrupt(signum, frame)  # a second Ctrl-C: stop now
            return
        flag.set(signum)

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield flag
    finally:
        for s, h in old.items():
            signal.signal(s, h)


@dataclass(frozen=True)
class GridRun:
    """What a grid run did.

    Attributes
    ----------
    total : int
        Points in the grid.
    skipped : int
        Points already in the results file (not recomputed).
    computed : int
        Points computed and written by this run.
    interrupted : bool
        Whether a stop request ended the run early.
    signum : int or None
        The signal that asked for the stop.
    """

    total: int
    skipped: int
    computed: int
    interrupted: bool
    signum: int | None = None


def run_grid(
    spec: GridSpec,
    out: Path,
    *,
    resume: bool = False,
    executor: ExecutorKind = ExecutorKind.INPROC,
    workers: int | None = None,
    scheduler: str | None = None,
    batch: int | None = None,
    log: Path | None = None,
    quiet: bool = True,
    stop: StopFlag | None = None,
    on_result: Callable[[GridResult], None] | None = None,
) -> GridRun:
    """Compute the points of ``spec`` not yet in ``out`` and append them as they finish.

    Parameters
    ----------
    spec : GridSpec
        The grid.
    out : Path
        Results CSV (see :mod:`usmdrive.grid.store`); created, or continued with ``resume``.
    resume : bool
        Skip the points ``out`` already has (its grid must be ``spec``).
    executor : ExecutorKind
        In-process (serial), a local process pool, or dask.
    workers : int, optional
        Pool size (default: every core).
    scheduler : str, optional
        Address of the dask scheduler (required for dask).
    batch : int, optional
        Points per task sent to a worker, or computed at a time in-process. Default:
        automatic (one a task with the power chain; with the ideal drive several, which
        run in lockstep, :func:`~usmdrive.grid.executors.auto_batch`; in-process a
        batch growing while it stays short). The rows are the same whatever the batch.
    log : Path, optional
        Appends ``index<TAB>wall seconds since start`` for every point computed (after
        its row is written): an audit of what this run computed.
    quiet : bool
        No progress bar.
    stop : StopFlag, optional
        Checked between points; set it to stop early.
    on_result : callable, optional
        Called with each result after its row is written.
    """
    stop = stop or StopFlag()
    done = read_done(out, spec) if resume else frozenset()
    todo = spec.tasks(skip=done)
    jit.compile_kernels()  # here once, before any worker would compile them on its own
    if executor is ExecutorKind.INPROC:
        results = run_inproc(todo, stop, batch)
    else:
        if batch is None:
            # the power chain's points take seconds each: one a task; the plant's
            # alone take milliseconds and run in lockstep: many a task
            slots = workers or os.cpu_count() or 1
            batch = (auto_batch(spec.size - len(done), slots)
                     if spec.drive is DriveKind.IDEAL else 1)
        if executor is ExecutorKind.POOL:
            results = run_pool(todo, stop, workers, batch)
        else:
            assert scheduler is not None, "dask needs a scheduler address"
            results = run_dask(todo, stop, scheduler, batch)
    computed = 0
    start = time.monotonic()
    log_fh = open(log, "a", encoding="utf-8") if log is not None else None  # noqa: SIM115
    bar = progress_bar(spec.size - len(done), "grid", quiet)
    try:
        with ResultsWriter(out, spec, append=resume) as writer:
            for result in results:
                writer.write(result)
                computed += 1
                if log_fh is not None:
                    log_fh.write(f"{result.index}\t{time.monotonic() - start:.3f}\n")
                    log_fh.flush()
                bar.update(1)
                if on_result is not None:
                    on_result(result)
    finally:
        bar.close()
        if log_fh is not None:
            log_fh.close()
        if hasattr(results, "close"):
            results.close()
    return GridRun(spec.size, len(done), computed, stop(), stop.signum)
