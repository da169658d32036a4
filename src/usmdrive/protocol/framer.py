"""Line framing: bytes from the serial link to frames, a pure function over a buffer.

``decode(buf)`` looks at the start of ``buf`` and returns ``(used, frame)``, pymodbus
style: ``used`` bytes may be dropped from the front of the buffer; ``used == 0`` means
"need more bytes". ``used > 0`` with ``frame is None`` means bytes were discarded
(a line end, an empty line, the head of an over-long line) and ``decode`` should be
called again.

Rules: a line ends with LF, CR LF or a lone CR (what picocom and many terminals send);
a CR LF pair is one line end, never an empty line, however the CR and the LF are split
between reads. The CR that ends a line is left at the front of the buffer, so the next
call sees whether an LF follows it; a CR at the front is dropped (with that LF) and
yields nothing. An empty line yields no frame either. A line of more than
``max_line`` bytes (terminator excluded) is discarded up to its line end and yields
one :attr:`FrameKind.OVERRUN` frame. A line of acceptable length with any byte outside
printable ASCII (TAB counts as white space) yields one :attr:`FrameKind.INVALID`
frame. While a line is unterminated the caller never needs to hold more than
``max_line + 1`` of its bytes. The frames depend only on the byte stream, not on how
it was chunked.
"""

from __future__ import annotations

import enum
import re
from dataclasses import dataclass

#: default longest line, bytes, CR LF excluded
MAX_LINE = 256

#: bytes allowed inside a line: printable ASCII and TAB
_ALLOWED = bytes(range(0x20, 0x7F)) + b"\t"
_CR, _LF = 0x0D, 0x0A
#: either byte that ends a line
_LINE_END = re.compile(b"[\r\n]")


class FrameKind(enum.Enum):
    """What a frame carries."""

    LINE = "line"  #: a complete, well-formed line of text
    OVERRUN = "overrun"  #: a line longer than the limit was discarded (-363)
    INVALID = "invalid"  #: a line with a byte outside printable ASCII was discarded (-101)


@dataclass(frozen=True)
class Frame:
    """One framed line.

    Attributes
    ----------
    kind : FrameKind
        Line, overrun or invalid character.
    text : str
        The line without its terminator (LINE only; empty otherwise).
    """

    kind: FrameKind
    text: str = ""


def decode(buf: bytes | bytearray, *, max_line: int = MAX_LINE) -> tuple[int, Frame | None]:
    """Frame the first line of ``buf``.

    Parameters
    ----------
    buf : bytes
        Received bytes not consumed yet.
    max_line : int
        Longest accepted line, bytes, terminator excluded.

    Returns
    -------
    used : int
        Bytes to drop from the front of ``buf`` (0: need more bytes).
    frame : Frame or None
        The frame, or None when more bytes are needed or bytes were discarded.
    """
    if not buf:
        return 0, None
    if buf[0] == _CR:
        # The end of the line before (or of an empty line): wait for the next byte,
        # an LF that belongs to it.
        if len(buf) == 1:
            return 0, None
        return (2 if buf[1] == _LF else 1), None
    if buf[0] == _LF:
        return 1, None  # an empty line
    # A line that fits has its end at index <= max_line.
    found = _LINE_END.search(buf, 0, max_line + 1)
    if found is None:
        if len(buf) <= max_line:
            return 0, None
        found = _LINE_END.search(buf, max_line + 1)
        if found is None:
            # Over-long and unterminated: keep only a tail that is still over-long,
            # so the line end, when it comes, still reports an overrun.
            return len(buf) - (max_line + 1), None
    end = found.start()
    # A CR stays for the next call, which drops it with the LF that may follow.
    used = end if buf[end] == _CR else end + 1
    if end > max_line:
        return used, Frame(FrameKind.OVERRUN)
    line = bytes(buf[:end])
    if line.translate(None, _ALLOWED):
        return used, Frame(FrameKind.INVALID)
    return used, Frame(FrameKind.LINE, line.decode("ascii"))


def decode_all(buf: bytes | bytearray, *, max_line: int = MAX_LINE) -> tuple[int, list[Frame]]:
    """Every frame at the front of ``buf``.

    Returns
    -------
    used : int
        Bytes consumed (the rest is an unterminated line, at most ``max_line + 1`` bytes
        of it worth keeping, or the CR that ended the last line).
    frames : list of Frame
        In stream order.
    """
    frames: list[Frame] = []
    pos = 0
    while True:
        used, frame = decode(buf[pos:], max_line=max_line)
        if used == 0:
            return pos, frames
        pos += used
        if frame is not None:
            frames.append(frame)
