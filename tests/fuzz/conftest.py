"""Fixtures of the fuzz tests: real virtual-clock engines behind interpreters."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import pytest

from usmdrive import params
from usmdrive.params import Params
from usmdrive.protocol import Interpreter
from usmdrive.sim import ClockKind, Engine


@pytest.fixture(scope="session")
def published() -> Params:
    return params.load()


@pytest.fixture(scope="session")
def engine_interpreter(published: Params) -> Callable[[], tuple[Engine, Interpreter]]:
    """A factory of fresh interpreters, each in front of its own real engine (virtual clock)."""

    def make() -> tuple[Engine, Interpreter]:
        engine = Engine(published, ClockKind.VIRTUAL)
        return engine, Interpreter(engine.firmware)

    return make


@pytest.fixture(autouse=True)
def _quiet_numpy_overflow():
    # A plant that blows up warns on every step; the tests judge it by its replies.
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        yield
