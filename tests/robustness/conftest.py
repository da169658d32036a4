"""Fixtures of the robustness tests: a fresh ``usmdrive serve`` per test."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from tests.robustness.serve_process import ServeProcess


@pytest.fixture
def start_server(tmp_path: Path) -> Iterator[Callable[..., ServeProcess]]:
    """``start_server(*args, **options)`` runs ``usmdrive serve ARGS`` (options of
    :class:`ServeProcess`); every one is stopped at teardown."""
    started: list[ServeProcess] = []

    def start(*args: str, **options: object) -> ServeProcess:
        server = ServeProcess(list(args), tmp_path, **options)  # type: ignore[arg-type]
        started.append(server)
        return server

    yield start
    for server in started:
        server.stop()


@pytest.fixture
def virtual_server(start_server: Callable[..., ServeProcess]) -> ServeProcess:
    """A virtual-clock server."""
    return start_server("--clock", "virtual")


@pytest.fixture(scope="module")
def shared_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServeProcess]:
    """One virtual-clock server for a whole module (starting one costs about a second).

    Tests using it start from ``*CLS`` and read back only what they set themselves.
    """
    server = ServeProcess(["--clock", "virtual"], tmp_path_factory.mktemp("shared"))
    yield server
    server.stop()
