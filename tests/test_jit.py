"""The switch between the compiled kernels and their references."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import usmdrive
from usmdrive import jit

PACKAGE = Path(usmdrive.__file__).parent


def _modules_with_kernels() -> set[str]:
    found = set()
    for path in PACKAGE.rglob("*.py"):
        if path.name == "jit.py":
            continue
        text = path.read_text(encoding="utf-8")
        if "jit.njit" in text or "jit.register_warmup(" in text:
            parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
            found.add(".".join(parts))
    return found


def test_every_module_with_kernels_is_listed() -> None:
    # compile_kernels(every=True) warms only what KERNEL_MODULES names: a kernel module
    # missing from it would be compiled by each process that first calls it
    assert _modules_with_kernels() == set(jit.KERNEL_MODULES)


def _python(code: str, switch: str) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, jit.ENV: switch}
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)


def test_the_switch_off_runs_the_references_without_numba() -> None:
    code = (
        "import importlib, sys\n"
        "from usmdrive import jit\n"
        "for name in jit.KERNEL_MODULES: importlib.import_module(name)\n"
        "took = jit.compile_kernels(every=True)\n"
        "print(jit.enabled(), took, len(jit._KERNELS), 'numba' in sys.modules)\n"
    )
    off = _python(code, "0")
    assert off.returncode == 0, off.stderr
    assert off.stdout.split() == ["False", "0.0", "0", "False"]
    on = _python(code, "1")
    assert on.returncode == 0, on.stderr
    assert on.stdout.split()[0] == "True" and on.stdout.split()[3] == "True"
    assert int(on.stdout.split()[2]) > 0


def test_a_bad_switch_value_stops_with_one_line() -> None:
    bad = _python("import usmdrive.jit", "yes")
    assert bad.returncode != 0
    assert bad.stderr.strip().splitlines()[-1] == (
        "usmdrive: USMDRIVE_JIT must be 0 or 1, not 'yes'"
    )


KERNEL = (
    "import numba\n"
    "from plant import callee\n"
    "step = numba.njit(cache=True)(callee.step)\n"
    "@numba.njit(cache=True)\n"
    "def run(x):\n"
    "    return step(x)\n"
)


def _run_kernel(root: Path, guarded: bool) -> str:
    code = (
        "import sys\n"
        f"sys.path.insert(0, {str(root)!r})\n"
        "from pathlib import Path\n"
        "from usmdrive import jit\n"
        + (f"jit.drop_stale_caches(Path({str(root)!r}))\n" if guarded else "")
        + "from plant import kernel\n"
        "print(kernel.run(1.0))\n"
    )
    done = _python(code, "1")
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_a_changed_callee_in_another_file_recompiles_its_callers(tmp_path) -> None:
    # numba checks a cached kernel against its own file only: edit the compiled callee
    # in another file and the caller's cache still runs the old callee
    (tmp_path / "power").mkdir()
    package = tmp_path / "plant"
    package.mkdir()
    (package / "__init__.py").write_text("")
    (package / "kernel.py").write_text(KERNEL)
    callee = package / "callee.py"
    callee.write_text("def step(x):\n    return x + 1.0\n")
    assert _run_kernel(tmp_path, guarded=True) == "2.0"
    callee.write_text("def step(x):\n    return x + 2.0\n")
    assert _run_kernel(tmp_path, guarded=False) == "2.0"  # numba alone: stale
    assert _run_kernel(tmp_path, guarded=True) == "3.0"
    assert _run_kernel(tmp_path, guarded=True) == "3.0"  # and cached again
    assert (package / "__pycache__" / jit.SOURCE_STAMP).is_file()


def test_every_kernel_is_compiled_from_a_package_the_cache_guard_watches() -> None:
    import importlib

    import pytest

    if not jit.enabled():
        pytest.skip("kernels disabled (USMDRIVE_JIT=0): none to place")
    for name in jit.KERNEL_MODULES:
        importlib.import_module(name)
    root = Path(usmdrive.__file__).resolve().parent
    watched = {root / name for name in jit.KERNEL_PACKAGES}
    sources = {Path(d.py_func.__code__.co_filename).resolve().parent for d in jit._KERNELS}
    assert sources and sources <= watched, sorted(map(str, sources - watched))


def test_the_import_stamps_the_caches_with_the_sources_digest() -> None:
    # usmdrive.jit ran the guard when this process imported it with the kernels on
    root = Path(usmdrive.__file__).resolve().parent
    stamp = root / jit.KERNEL_PACKAGES[0] / "__pycache__" / jit.SOURCE_STAMP
    if not jit.enabled() or os.environ.get("NUMBA_CACHE_DIR"):
        assert jit.drop_stale_caches(root) is False
        return
    assert stamp.read_text(encoding="ascii") == jit.source_digest(root)
    assert jit.drop_stale_caches(root) is False  # nothing stale: every cache kept
