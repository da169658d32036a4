"""Line framing: terminators, overruns, invalid characters, chunking invariance."""

from __future__ import annotations

import re

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from usmdrive.protocol.framer import MAX_LINE, Frame, FrameKind, decode, decode_all


def frames_of(stream: bytes, chunks: list[int] | None = None, max_line: int = MAX_LINE):
    """Frames of ``stream`` fed in pieces (cut at ``chunks`` offsets), and the rest held."""
    cuts = sorted({c for c in (chunks or []) if 0 < c < len(stream)})
    buf = bytearray()
    frames: list[Frame] = []
    held_max = 0
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        buf += stream[a:b]
        used, got = decode_all(buf, max_line=max_line)
        del buf[:used]
        frames.extend(got)
        held_max = max(held_max, len(buf))
    return frames, bytes(buf), held_max


def test_lf_cr_lf_and_a_lone_cr_end_a_line() -> None:
    assert decode(b"FREQ?\n") == (6, Frame(FrameKind.LINE, "FREQ?"))
    # The CR stays, for the next call to see whether an LF belongs to it.
    assert decode(b"FREQ?\r\nMODE?\n") == (5, Frame(FrameKind.LINE, "FREQ?"))
    assert decode(b"\r\nMODE?\n") == (2, None)
    assert decode(b"FREQ?\r") == (5, Frame(FrameKind.LINE, "FREQ?"))
    assert decode(b"\rMODE?\r") == (1, None)
    assert frames_of(b"FREQ?\rMODE?\r\nFREQ 1\n")[0] == [
        Frame(FrameKind.LINE, "FREQ?"),
        Frame(FrameKind.LINE, "MODE?"),
        Frame(FrameKind.LINE, "FREQ 1"),
    ]


def test_a_lone_cr_at_the_end_waits_for_the_next_byte_only() -> None:
    # The line is framed at once (a terminal's Enter gets its reply); only the CR
    # itself waits to see whether an LF comes with it.
    frames, rest, _ = frames_of(b"*IDN?\r")
    assert frames == [Frame(FrameKind.LINE, "*IDN?")]
    assert rest == b"\r"
    assert decode(b"\r") == (0, None)


@pytest.mark.parametrize("cuts", [[], [6], [5], [5, 6], [1, 2, 3, 4, 5, 6, 7]])
def test_cr_lf_split_between_reads_is_one_line_end(cuts: list[int]) -> None:
    frames, rest, _ = frames_of(b"*IDN?\r\nFREQ?\r\n", cuts)
    assert frames == [Frame(FrameKind.LINE, "*IDN?"), Frame(FrameKind.LINE, "FREQ?")]
    assert rest == b""


def test_need_more_bytes_without_lf() -> None:
    assert decode(b"FREQ 475") == (0, None)
    assert decode(b"") == (0, None)


def test_empty_line_yields_no_frame() -> None:
    assert decode(b"\n") == (1, None)
    assert decode(b"\r\n") == (2, None)
    assert frames_of(b"\n\r\r\n\n\r")[0] == []
    assert decode(b"  \n") == (3, Frame(FrameKind.LINE, "  "))  # white space is a line


def test_tab_is_white_space_not_invalid() -> None:
    assert decode(b"FREQ\t47500\n") == (11, Frame(FrameKind.LINE, "FREQ\t47500"))


@pytest.mark.parametrize("bad", [b"\x00", b"\x7f", b"\xff", b"\x1b"])
def test_byte_outside_printable_ascii_invalidates_the_line(bad: bytes) -> None:
    line = b"FREQ " + bad + b"47500\n"
    assert decode(line) == (len(line), Frame(FrameKind.INVALID))


def test_a_cr_inside_a_line_ends_it() -> None:
    assert frames_of(b"FREQ \r47500\n")[0] == [
        Frame(FrameKind.LINE, "FREQ "),
        Frame(FrameKind.LINE, "47500"),
    ]
    assert frames_of(b"A\r\r\n")[0] == [Frame(FrameKind.LINE, "A")]  # then an empty line


def test_line_of_exactly_max_bytes_is_accepted_with_and_without_cr() -> None:
    body = b"A" * MAX_LINE
    assert decode(body + b"\n") == (MAX_LINE + 1, Frame(FrameKind.LINE, body.decode()))
    assert decode(body + b"\r\n") == (MAX_LINE, Frame(FrameKind.LINE, body.decode()))
    assert decode(body + b"\r") == (MAX_LINE, Frame(FrameKind.LINE, body.decode()))


def test_one_byte_too_long_is_an_overrun() -> None:
    body = b"A" * (MAX_LINE + 1)
    assert decode(body + b"\n") == (MAX_LINE + 2, Frame(FrameKind.OVERRUN))
    assert decode(body + b"\r\n") == (MAX_LINE + 1, Frame(FrameKind.OVERRUN))
    assert frames_of(body + b"\rFREQ?\r")[0] == [
        Frame(FrameKind.OVERRUN),
        Frame(FrameKind.LINE, "FREQ?"),
    ]


def test_overrun_wins_over_invalid_character() -> None:
    assert decode(b"\x00" * 300 + b"\n")[1] == Frame(FrameKind.OVERRUN)


def test_long_unterminated_line_is_trimmed_and_still_overruns() -> None:
    stream = b"X" * 10_000 + b"\nFREQ?\n"
    frames, rest, held = frames_of(stream, chunks=list(range(0, 10_000, 7)))
    assert frames == [Frame(FrameKind.OVERRUN), Frame(FrameKind.LINE, "FREQ?")]
    assert rest == b""
    assert held <= MAX_LINE + 1


def test_unterminated_garbage_held_is_bounded() -> None:
    used, frame = decode(b"Y" * 5000)
    assert frame is None
    assert 5000 - used == MAX_LINE + 1


def test_trimmed_tail_still_overruns_at_a_cr() -> None:
    # The kept tail must stay over-long, whichever line end comes.
    stream = b"Z" * 400
    frames, rest, _ = frames_of(stream, chunks=[300])
    assert frames == []
    assert frames_of(rest + b"\r")[0] == [Frame(FrameKind.OVERRUN)]
    assert frames_of(rest + b"\n")[0] == [Frame(FrameKind.OVERRUN)]


def test_small_max_line() -> None:
    assert decode(b"abcd\n", max_line=4) == (5, Frame(FrameKind.LINE, "abcd"))
    assert decode(b"abcde\n", max_line=4) == (6, Frame(FrameKind.OVERRUN))


_BYTE_STREAMS = st.lists(
    st.one_of(
        st.binary(max_size=40),
        st.sampled_from([b"\n", b"\r\n", b"\r", b"FREQ?", b"A" * 255, b"B" * 300, b"\x00"]),
    ),
    max_size=30,
).map(b"".join)


@settings(max_examples=200, deadline=None)
@given(stream=_BYTE_STREAMS, cuts=st.lists(st.integers(0, 3000), max_size=20))
def test_chunking_does_not_change_the_frames(stream: bytes, cuts: list[int]) -> None:
    whole, rest_whole, _ = frames_of(stream)
    chunked, rest_chunked, held = frames_of(stream, cuts)
    assert chunked == whole
    assert held <= MAX_LINE + 1
    # What is held back is the unterminated tail (possibly trimmed), or the CR that
    # ended the last line: no line end inside it.
    assert b"\n" not in rest_chunked
    assert b"\r" not in rest_chunked[1:]
    assert len(whole) == len(_model_lines(stream))
    assert rest_whole == rest_chunked or len(rest_chunked) == MAX_LINE + 1


def _model_lines(stream: bytes) -> list[bytes]:
    """The non-empty terminated lines of ``stream`` (CR LF, CR or LF ends each)."""
    *lines, _ = re.split(rb"\r\n|\r|\n", stream)
    return [line for line in lines if line]


@settings(max_examples=200, deadline=None)
@given(garbage=st.binary(max_size=600))
def test_resync_after_garbage(garbage: bytes) -> None:
    """After any garbage and one LF, the next well-formed line frames intact."""
    frames, _, _ = frames_of(garbage + b"\n*IDN?\r\n")
    assert frames[-1] == Frame(FrameKind.LINE, "*IDN?")


@pytest.mark.slow
@settings(max_examples=5000, deadline=None)
@given(stream=_BYTE_STREAMS, cuts=st.lists(st.integers(0, 3000), max_size=60))
def test_chunking_invariance_deep(stream: bytes, cuts: list[int]) -> None:
    assert frames_of(stream, cuts)[0] == frames_of(stream)[0]
