"""Test doubles for the pty transport: small handlers standing in for the interpreter."""

from __future__ import annotations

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
        out = bytearray()
        for line in lines:
            out += IDN_REPLY if line.strip() == b"*IDN?" else line + b"\n"
        return bytes(out)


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
