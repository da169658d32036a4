"""Where grid points are computed: in this process, a local process pool, or dask.

Every executor runs the same function (:func:`usmdrive.grid.lockstep.compute_batch`)
on batches of the same self-contained tasks, so the rows are bit-identical whichever
runs them and however the points are batched (a batch of the ideal drive runs in
lockstep). The executors hand results back as points finish (not in grid order) and keep only a
bounded number of points in flight, so a stop request takes effect quickly: nothing
new is started, the points already running are finished and handed back.
"""

from __future__ import annotations

import concurrent.futures as cf
import enum
import itertools
import multiprocessing
import os
import re
import signal
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Any

from usmdrive.errors import UsageError
from usmdrive.grid.lockstep import compute_batch
from usmdrive.grid.point import GridResult
from usmdrive.grid.spec import GridTask

#: how long a wait for results lasts before the stop flag is looked at again, s
POLL_S = 0.2
#: how often a pool worker checks that the sweep that started it is still there, s
PARENT_CHECK_S = 1.0
#: most points of one automatic batch (the ideal drive's points run in lockstep)
MAX_AUTO_BATCH = 64
#: an in-process batch grows while it takes less than this, s
INPROC_BATCH_S = 0.1


#: what a dask scheduler address looks like (protocol optional, a port required)
_SCHEDULER_ADDRESS = re.compile(r"^((tcp|tls)://)?[A-Za-z0-9.\-\[\]:]+:\d+$")


class ExecutorKind(enum.Enum):
    """Which executor computes the points."""

    INPROC = "inproc"  #: serially in this process
    POOL = "pool"  #: a process pool over the local cores
    DASK = "dask"  #: a dask.distributed cluster


def _batches(tasks: Iterable[GridTask], size: int) -> Iterator[list[GridTask]]:
    batch: list[GridTask] = []
    for t in tasks:
        batch.append(t)
        if len(batch) == size:
            yield batch
            batch = []
    if batch:
        yield batch


def run_inproc(tasks: Iterable[GridTask], stop: Callable[[], bool],
               batch: int | None = None) -> Iterator[GridResult]:
    """Compute the points here, ``batch`` at a time; stops between batches.

    With ``batch`` None the batch starts at one point and doubles (up to
    :data:`MAX_AUTO_BATCH`) while a batch takes less than :data:`INPROC_BATCH_S`, so a
    stop request still takes effect within a fraction of a second.
    """
    size = batch or 1
    pending = iter(tasks)
    while not stop():
        chunk = list(itertools.islice(pending, size))
        if not chunk:
            return
        started = time.monotonic()
        yield from compute_batch(chunk)
        if batch is None and time.monotonic() - started < INPROC_BATCH_S:
            size = min(2 * size, MAX_AUTO_BATCH)


def auto_batch(points: int, slots: int) -> int:
    """Points per task for ``points`` cheap points on ``slots`` workers: at least four
    tasks a worker (a stop request and the load balance stay fine-grained), at most
    :data:`MAX_AUTO_BATCH` points (what one lockstep call handles well)."""
    return max(1, min(MAX_AUTO_BATCH, points // (4 * max(1, slots))))


def _alive(pid: int) -> bool:
    """The process ``pid`` runs (a zombie, killed but not yet reaped, does not)."""
    if os.path.isdir("/proc"):
        try:
            with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
                return stat.read().rsplit(")", 1)[1].split()[0] != "Z"
        except FileNotFoundError:
            return False
    # no /proc here: a zombie still counts as alive (the fork server's exit reparents
    # the worker all the same)
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True


def _watch_parent(sweep_pid: int, parent_pid: int) -> None:
    # A worker's parent is the fork server, not the sweep: watch both. A killed sweep
    # stays a zombie until reaped (and its reaper may be waiting for this worker to
    # close the pipes it inherited), so being alive is judged by its state, not by
    # os.kill(pid, 0); the fork server going away reparents this worker.
    while True:
        time.sleep(PARENT_CHECK_S)
        if os.getppid() != parent_pid or not _alive(sweep_pid):
            os._exit(1)  # the sweep was killed: nobody will read this worker's results


def _init_worker(sweep_pid: int) -> None:
    # Ctrl-C reaches the whole process group: the parent decides what stops.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # A parent killed outright (SIGKILL) cannot shut the pool down; do not outlive it.
    # (Watching only for a parent other than the sweep made every worker quit after
    # its first check: with the forkserver context the parent is the fork server, so a
    # pool run longer than a second broke.)
    threading.Thread(target=_watch_parent, args=(sweep_pid, os.getppid()),
                     daemon=True).start()


def _windowed(
    submit: Callable[[list[GridTask]], Any],
    wait_some: Callable[[set[Any]], tuple[set[Any], set[Any]]],
    result: Callable[[Any], list[GridResult]],
    cancel: Callable[[Any], bool],
    tasks: Iterable[GridTask],
    window: int,
    batch: int,
    stop: Callable[[], bool],
) -> Iterator[GridResult]:
    """Keep ``window`` batches in flight; yield results as they finish; honour ``stop``."""
    pending = iter(_batches(tasks, batch))
    running: set[Any] = set()
    exhausted = False
    while True:
        while not exhausted and not stop() and len(running) < window:
            nxt = next(pending, None)
            if nxt is None:
                exhausted = True
                break
            running.add(submit(nxt))
        if not running:
            return
        if stop():
            # Nothing new: cancel what has not started, finish what has.
            running = {f for f in running if not cancel(f)}
            exhausted = True
            if not running:
                return
        done, running = wait_some(running)
        for fut in done:
            yield from result(fut)


def run_pool(tasks: Iterable[GridTask], stop: Callable[[], bool], workers: int | None = None,
             batch: int = 1) -> Iterator[GridResult]:
    """Compute the points in a pool of ``workers`` local processes (default: all cores)."""
    workers = workers or os.cpu_count() or 1
    # forkserver: workers do not inherit this process's threads (the fsync thread).
    context = multiprocessing.get_context("forkserver")
    with cf.ProcessPoolExecutor(workers, mp_context=context, initializer=_init_worker,
                                initargs=(os.getpid(),)) as pool:

        def wait_some(running: set[Any]) -> tuple[set[Any], set[Any]]:
            done, rest = cf.wait(running, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
            return set(done), set(rest)

        yield from _windowed(lambda b: pool.submit(compute_batch, b), wait_some,
                             lambda f: f.result(), lambda f: f.cancel(), tasks,
                             2 * workers, batch, stop)


def run_dask(tasks: Iterable[GridTask], stop: Callable[[], bool], scheduler: str,
             batch: int = 1) -> Iterator[GridResult]:
    """Compute the points on the dask.distributed cluster at ``scheduler`` (``tcp://h:p``).

    Connects at once (a wrong address fails before anything is written); the workers
    must have this version of usmdrive installed.
    """
    try:
        import distributed
    except ImportError as exc:
        raise UsageError("--executor dask needs dask.distributed installed") from exc
    if not _SCHEDULER_ADDRESS.match(scheduler):
        # refused before a Client exists: a half-built one lingers for its timeout
        raise UsageError(f"--scheduler {scheduler!r}: expected tcp://HOST:PORT")
    try:
        client = distributed.Client(scheduler, timeout=10, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(f"--scheduler {scheduler}: cannot connect ({exc})") from exc
    return _dask_results(distributed, client, tasks, stop, batch)


def _dask_results(distributed: Any, client: Any, tasks: Iterable[GridTask],
                  stop: Callable[[], bool], batch: int) -> Iterator[GridResult]:
    try:
        n_workers = max(1, sum(w.get("nthreads", 1) for w in
                               client.scheduler_info()["workers"].values()))

        def wait_some(running: set[Any]) -> tuple[set[Any], set[Any]]:
            try:
                with client.as_current():
                    done, rest = distributed.wait(list(running), timeout=POLL_S,
                                                  return_when="FIRST_COMPLETED")
            except TimeoutError:
                return set(), running
            return set(done), set(rest)

        def cancel(fut: Any) -> bool:
            if fut.done():
                return False
            fut.cancel()
            return True

        yield from _windowed(lambda b: client.submit(compute_batch, b, pure=False), wait_some,
                             lambda f: f.result(), cancel, tasks, 2 * n_workers, batch, stop)
    finally:
        client.close()
