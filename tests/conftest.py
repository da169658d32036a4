"""Suite-wide set-up: the numeric kernels compiled once, before any test runs."""

from __future__ import annotations

import pytest

from usmdrive import jit


def pytest_configure(config: pytest.Config) -> None:
    # In the controlling process only (an xdist worker has ``workerinput``): with a cold
    # numba cache, every worker and every server a test starts would otherwise compile
    # the same kernels at once, on the same two cores.
    if hasattr(config, "workerinput"):
        return
    jit.compile_kernels(every=True)
