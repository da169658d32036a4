"""Test doubles for the pty transport: small handlers standing in for the interpreter."""

from __future__ import annotations

import time

IDN_REPLY = b"TEST,DOUBLE,0,1\n"


class EchoHandler:
    """Returns every byte it is fed and keeps a copy."""

    def __init__(self) -> None:
        self.received = bytearray()

    def feed(self, data: bytes) -> bytes:
        self.received += data
        return data


class IdnHandler:
    """Line-based double: answers ``*IDN?``, echoes any other complete line."""

    def __init__(self) -> None:
        self.received = bytearray()
        self._partial = b""

    def feed(self, data: bytes) -> bytes:
        self.received += data
        self._partial += data
        *lines, self._partial = self._partial.split(b"\n")
        return b"".join(self.answer(line) for line in lines)

    def answer(self, line: bytes) -> bytes:
        """The reply to one complete line (without its LF)."""
        return IDN_REPLY if line.strip() == b"*IDN?" else line + b"\n"


class FloodHandler:
    """Answers every byte with one reply line of ``line_bytes`` bytes (LF included)."""

    def __init__(self, line_bytes: int) -> None:
        self.line = b"x" * (line_bytes - 1) + b"\n"

    def feed(self, data: bytes) -> bytes:
        return self.line * len(data)


class ForgetfulIdnHandler(IdnHandler):
    """:class:`IdnHandler` that forgets its partial line on a hang-up, as the interpreter does."""

    def __init__(self) -> None:
        super().__init__()
        self.discards = 0

    def discard_input(self) -> None:
        self.discards += 1
        self._partial = b""


class SlowIdnHandler(ForgetfulIdnHandler):
    """:class:`ForgetfulIdnHandler` that works ``seconds`` on a ``SLOW`` line, then replies.

    Stands in for a line that runs long (``SYST:STEP 10`` on a real engine).
    """

    SLOW_REPLY = b"slow done\n"

    def __init__(self, seconds: float) -> None:
        super().__init__()
        self.seconds = seconds
        self.slow_lines = 0

    def answer(self, line: bytes) -> bytes:
        if line != b"SLOW":
            return super().answer(line)
        end = time.monotonic() + self.seconds
        while time.monotonic() < end:
            pass  # busy, holding the GIL as the engine's Python does
        self.slow_lines += 1
        return self.SLOW_REPLY
