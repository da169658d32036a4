"""The switch between compiled kernels (numba) and their plain-Python references.

Every hot numeric path has two implementations: the plain-Python one, which is the
reference the tests hold the other to, and a kernel compiled with numba. The
environment variable ``USMDRIVE_JIT`` chooses: unset or ``1`` runs the kernels, ``0``
runs the references everywhere (read once, at import). Kernels are compiled on first
use and cached on disk by numba (``cache=True``), so only the first run after an
install pays the compile; :func:`compile_kernels` does it up front and says so once on
stderr with the time it took.
"""

from __future__ import annotations

import hashlib
import importlib
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])

ENV = "USMDRIVE_JIT"


def _read_switch() -> bool:
    value = os.environ.get(ENV, "1").strip()
    if value not in ("0", "1", ""):
        # a typo must not silently pick one path
        raise SystemExit(f"usmdrive: {ENV} must be 0 or 1, not {value!r}")
    return value != "0"


#: whether the compiled kernels run (False: the plain-Python references everywhere)
ENABLED: bool = _read_switch()

#: every module that defines kernels (each registers its warm-up when imported)
KERNEL_MODULES = (
    "usmdrive.plant.kernel",
    "usmdrive.plant.kernel_batch",
    "usmdrive.power.envelope_kernels",
    "usmdrive.power.switch_kernel",
)

#: warm-up calls of every kernel module, registered at its import: name -> call
_WARMUPS: dict[str, Callable[[], None]] = {}
_compiled_once = False
#: every dispatcher :func:`njit` made, for the cache statistics
_KERNELS: list[Any] = []


#: the subpackages whose sources the kernels are compiled from (kernel modules, and the
#: plain functions of other modules they compile as they stand)
KERNEL_PACKAGES = ("plant", "power")
#: digest of those sources the on-disk caches were built from, in the first one's
#: ``__pycache__``
SOURCE_STAMP = "usmdrive-kernels.sha256"


def source_digest(root: Path) -> str:
    """SHA-256 (hex) of this module and every source of :data:`KERNEL_PACKAGES` under
    ``root`` (the ``usmdrive`` package directory)."""
    digest = hashlib.sha256(Path(__file__).read_bytes())
    for name in KERNEL_PACKAGES:
        for source in sorted((root / name).glob("*.py")):
            digest.update(source.name.encode())
            digest.update(source.read_bytes())
    return digest.hexdigest()


def drop_stale_caches(root: Path) -> bool:
    """Delete numba's caches of the kernel packages under ``root`` if their sources
    changed since the caches were built; True if any were deleted.

    numba checks a cached kernel against its own file's timestamp only: a kernel that
    calls a compiled function of another file (``plant/kernel.py`` compiles
    ``contact.py``'s) keeps that function's old code when only the other file changes,
    as an editable install does after a ``git pull``. A digest of the sources
    (:func:`source_digest`) kept beside the caches catches it. A ``__pycache__`` that
    cannot be written is left alone (numba then caches elsewhere, and an installed
    package's files change only by a reinstall, which numba sees), and so is everything
    when ``NUMBA_CACHE_DIR`` puts numba's caches in a directory of the user's choosing.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return False
    packages = [root / name for name in KERNEL_PACKAGES]
    stamp = packages[0] / "__pycache__" / SOURCE_STAMP
    wanted = source_digest(root)
    try:
        if stamp.read_text(encoding="ascii") == wanted:
            return False
    except (OSError, UnicodeDecodeError):
        pass  # no stamp yet (or a damaged one): caches of unknown sources
    dropped = False
    try:
        for package in packages:
            for cached in (package / "__pycache__").glob("*.nb[ic]"):
                cached.unlink(missing_ok=True)
                dropped = True
        stamp.parent.mkdir(exist_ok=True)
        # whole or not at all: processes starting together read it
        partial = stamp.with_name(f"{SOURCE_STAMP}.{os.getpid()}")
        partial.write_text(wanted, encoding="ascii")
        os.replace(partial, stamp)
    except OSError:
        return dropped
    return dropped


if ENABLED:
    drop_stale_caches(Path(__file__).resolve().parent)


def enabled() -> bool:
    """True when the compiled kernels run, False when the references do."""
    return ENABLED


def njit(fn: F | None = None, **options: Any) -> Any:
    """``numba.njit(cache=True, nogil=True)`` when the kernels are enabled.

    With ``USMDRIVE_JIT=0`` the function is returned unchanged (numba is not even
    imported), so a kernel's body can also be read and stepped through as Python.
    """

    def wrap(f: F) -> F:
        if not ENABLED:
            return f
        import numba

        settings = {"cache": True, "nogil": True, **options}
        dispatcher = numba.njit(**settings)(f)
        _KERNELS.append(dispatcher)
        return dispatcher  # type: ignore[no-any-return]

    return wrap(fn) if fn is not None else wrap


def register_warmup(name: str, call: Callable[[], None]) -> None:
    """Register ``call``, which runs every kernel of module ``name`` once on small inputs."""
    _WARMUPS[name] = call


def compile_kernels(stream: IO[str] | None = None, *, every: bool = False) -> float:
    """Compile (or load from cache) every registered kernel; return the seconds it took.

    ``every`` imports all of :data:`KERNEL_MODULES` first, so that the kernels of
    modules this process has not imported are compiled too (a warm cache for processes
    started later). The first time in a process that something had to be compiled
    rather than loaded from numba's cache, one line goes to ``stream`` (stderr by
    default) with the time. A no-op returning 0.0 when the kernels are disabled.
    """
    global _compiled_once
    if not ENABLED or _compiled_once:
        return 0.0
    _compiled_once = True
    started = time.perf_counter()
    if every:
        for name in KERNEL_MODULES:
            importlib.import_module(name)
    for call in list(_WARMUPS.values()):
        call()
    took = time.perf_counter() - started
    # a signature numba compiled rather than loaded from its on-disk cache
    misses = sum(sum(d.stats.cache_misses.values()) for d in _KERNELS)
    if misses:
        out = stream if stream is not None else sys.stderr
        out.write(
            f"usmdrive: compiled {misses} numeric kernel(s) in {took:.1f} s "
            "(once after an install; later runs load them from numba's cache)\n"
        )
        out.flush()
    return took
