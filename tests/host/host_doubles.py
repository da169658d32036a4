"""A scripted SCPI drive double: canned replies, injected errors, a real error queue."""

from __future__ import annotations

from collections import deque

NO_ERROR = (0, "No error")
UNDEFINED_HEADER = (-113, "Undefined header")


class ScriptedDrive:
    """Line-based handler that records each command and answers from a script.

    Parameters
    ----------
    replies : dict
        Exact command text -> reply line (without LF) for queries; ``None`` as a
        reply means: answer nothing and queue nothing (a silent drive).
    errors : dict
        Exact command text -> (code, text) pushed onto the queue; no reply.

    Any other query is an undefined header (-113); any other set command is
    accepted silently. ``SYST:ERR?`` pops the queue, ``SYST:ECHO? <n>`` replies ``n``.
    The replies of one line form one response message, joined by ``;`` (IEEE 488.2
    section 8.4). ``MUTE`` makes the double stop answering anything (a hung drive)
    until ``UNMUTE``.
    """

    def __init__(
        self,
        replies: dict[str, str | None] | None = None,
        errors: dict[str, tuple[int, str]] | None = None,
    ) -> None:
        self.replies = dict(replies or {})
        self.errors = dict(errors or {})
        self.commands: list[str] = []
        self.queue: deque[tuple[int, str]] = deque()
        self._partial = b""
        self.muted = False

    def feed(self, data: bytes) -> bytes:
        self._partial += data
        *lines, self._partial = self._partial.split(b"\n")
        out = []
        for raw in lines:
            units = []
            for command in raw.decode("ascii").strip("\r").split(";"):
                reply = self._execute(command.strip())
                if reply is not None:
                    units.append(reply)
            if units and not self.muted:
                out.append(";".join(units).encode("ascii") + b"\n")
        return b"".join(out)

    def _execute(self, command: str) -> str | None:
        if not command:
            return None
        self.commands.append(command)
        if command in ("MUTE", "UNMUTE"):
            self.muted = command == "MUTE"
            return None
        words = command.lstrip(":").split()
        if len(words) == 2 and words[0].upper() == "SYST:ECHO?":
            return words[1]
        if command.upper() == "SYST:ERR?":
            code, text = self.queue.popleft() if self.queue else NO_ERROR
            quoted = text.replace('"', '""')  # SCPI doubles quotes inside strings
            return f'{code},"{quoted}"'
        if command in self.errors:
            self.queue.append(self.errors[command])
            return None
        if "?" not in command.split(None, 1)[0]:
            return None
        if command in self.replies:
            return self.replies[command]
        self.queue.append(UNDEFINED_HEADER)
        return None
