"""A test double for the fuzz tests: an instrument that records and cannot fail."""

from __future__ import annotations

from usmdrive.protocol import Command


class RecordingInstrument:
    """Records every command; every query answers 1.5 (an instrument that cannot fail)."""

    def __init__(self) -> None:
        self.commands: list[Command] = []

    def execute(self, command: Command) -> object | None:
        self.commands.append(command)
        return 1.5 if command.query else None

    def device_errors(self) -> list[tuple[int, str]]:
        return []
