"""Hypothesis settings for the fuzz tests: a bounded default run and a deep one.

``USMDRIVE_FUZZ_PROFILE=deep`` (or running the ``fuzz``-marked tests, which always use
the deep budget) raises the example counts; the default keeps the whole directory to
a few seconds. The settings are built per test, never loaded as the global profile,
so the rest of the suite keeps its own Hypothesis defaults. The default budget is
derandomized: a fixed sample of examples, the same on every run.
"""

from __future__ import annotations

import os

from hypothesis import HealthCheck, settings

#: environment variable that picks the budget of the unmarked fuzz tests
PROFILE_VARIABLE = "USMDRIVE_FUZZ_PROFILE"
#: how many times more examples the deep profile runs
DEEP_FACTOR = 50


def deep() -> bool:
    """Whether the deep profile was asked for in the environment."""
    return os.environ.get(PROFILE_VARIABLE, "").strip().lower() == "deep"


def budget(examples: int, *, deep_run: bool = False, **extra: object) -> settings:
    """Settings for ``examples`` examples (times :data:`DEEP_FACTOR` in the deep profile).

    Parameters
    ----------
    examples : int
        Examples in the default run.
    deep_run : bool
        Use the deep budget whatever the environment says (``fuzz``-marked tests).
    extra
        Further :class:`hypothesis.settings` fields.
    """
    deep_budget = deep_run or deep()
    n = examples * DEEP_FACTOR if deep_budget else examples
    # The default run is a fixed sample (the same examples on every machine, so CI does
    # not turn red by chance on a bug only the deep run is meant to hunt); the deep run
    # explores with fresh randomness and the example database.
    return settings(max_examples=n, deadline=None, derandomize=not deep_budget,
                    suppress_health_check=[HealthCheck.too_slow], **extra)  # type: ignore[arg-type]
