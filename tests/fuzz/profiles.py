"""Hypothesis settings for the fuzz tests: a bounded default run and a deep one.

``USMDRIVE_FUZZ_PROFILE=deep`` (or running the ``fuzz``-marked tests, which always use
the deep budget) raises the example counts; the default keeps the whole directory to
a few seconds. The settings are built per test, never loaded as the global profile,
so the rest of the suite keeps its own Hypothesis defaults.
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
    n = examples * DEEP_FACTOR if (deep_run or deep()) else examples
    return settings(max_examples=n, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow], **extra)  # type: ignore[arg-type]
