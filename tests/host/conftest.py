"""Fixtures for the host tests: a scripted drive double served on a real pty."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import pytest
from host_doubles import ScriptedDrive

from usmdrive.transport import BackgroundServer


@pytest.fixture
def drive_on_pty() -> Iterator[Callable[..., tuple[str, ScriptedDrive]]]:
    """``drive_on_pty(replies, errors) -> (port path, double)``; servers close at teardown."""
    servers: list[BackgroundServer] = []

    def start(
        replies: dict[str, str | None] | None = None,
        errors: dict[str, tuple[int, str]] | None = None,
    ) -> tuple[str, ScriptedDrive]:
        double = ScriptedDrive(replies, errors)
        servers.append(BackgroundServer(double))
        return servers[-1].path, double

    yield start
    for server in servers:
        server.close()
