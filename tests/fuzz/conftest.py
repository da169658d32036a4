"""Fixtures of the fuzz tests: a recording instrument and a real virtual-clock engine."""

from __future__ import annotations

import warnings
from collections.abc import Callable

import pytest

from usmdrive import params
from usmdrive.params import Params
from usmdrive.protocol import Command, Interpreter
from usmdrive.sim import ClockKind, Engine


class RecordingInstrument:
    """Records every command; every query answers 1.5 (an instrument that cannot fail)."""

    def __init__(self) -> None:
        self.commands: list[Command] = []

    def execute(self, command: Command) -> object | None:
        self.commands.append(command)
        return 1.5 if command.query else None

    def device_errors(self) -> list[tuple[int, str]]:
        return []


@pytest.fixture(scope="session")
def published() -> Params:
    return params.load()


@pytest.fixture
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
