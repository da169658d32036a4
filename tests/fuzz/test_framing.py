"""Framer, lexer, parser and interpreter: chunking, resync and no escaping exception.

The interpreter properties run with a real :class:`~usmdrive.sim.Engine` (virtual
clock) behind it, so the firmware model executes whatever the fuzzer makes of the
command table, not a test double.
"""

from __future__ import annotations

import re

from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz.instruments import RecordingInstrument
from tests.fuzz.profiles import budget
from usmdrive.protocol import CommandId, FrameKind, Interpreter, Limit, ScpiError, parse_line
from usmdrive.protocol.framer import MAX_LINE, decode_all
from usmdrive.protocol.interpreter import LOCAL_COMMANDS
from usmdrive.protocol.lexer import lex_line
from usmdrive.testing import strategies as usm

#: commands whose cost grows with their argument; stepped separately, with small values
_COSTLY = (CommandId.SYST_STEP,)
#: a stream of valid and invalid lines, garbage and explicit small time steps
_LINES = st.lists(
    st.one_of(
        st.lists(
            st.one_of(usm.valid_commands(exclude=_COSTLY), usm.invalid_commands()),
            min_size=1,
            max_size=4,
        ).map(lambda us: usm.join_units([u.text for u in us]).encode("ascii") + b"\n"),
        usm.garbage_line(max_size=80),
        st.sampled_from(
            [b"SYST:STEP 0.002\n", b"OUTP ON;:SYST:STEP 0.01\n", b"SYST:STEP 0.05;:MEAS:SPE?\n"]
        ),
    ),
    max_size=10,
).map(b"".join)


def _frames(stream: bytes, pieces: list[bytes]) -> list:
    """Frames of ``stream`` delivered as ``pieces`` (a buffer kept as a serial port would)."""
    buf = bytearray()
    frames = []
    for piece in pieces:
        buf += piece
        used, got = decode_all(buf)
        del buf[:used]
        assert len(buf) <= MAX_LINE + 1
        frames.extend(got)
    return frames


@budget(300)
@given(stream=usm.garbage_bytes(max_size=700), data=st.data())
def test_framer_gives_the_same_frames_in_any_chunking(stream: bytes, data: st.DataObject) -> None:
    pieces = data.draw(usm.chunked(stream, max_pieces=30))
    assert _frames(stream, pieces) == _frames(stream, [stream])


def _commands_and_errors(pieces: list[bytes]) -> tuple[list, list, bytes]:
    instrument = RecordingInstrument()
    interp = Interpreter(instrument)
    replies = b"".join(interp.feed(p) for p in pieces)
    return instrument.commands, interp.error_queue.pop_all(), replies


_MIXED = st.lists(
    st.one_of(
        usm.garbage_bytes(max_size=120),
        st.lists(
            st.one_of(usm.valid_commands(), usm.invalid_commands()), min_size=1, max_size=4
        ).map(lambda us: usm.join_units([u.text for u in us]).encode("ascii") + b"\n"),
    ),
    max_size=8,
).map(b"".join)


@budget(300)
@given(stream=_MIXED, data=st.data())
def test_any_bytes_in_any_chunking_give_the_same_commands_and_errors(
    stream: bytes, data: st.DataObject
) -> None:
    pieces = data.draw(usm.chunked(stream, max_pieces=30))
    assert _commands_and_errors(pieces) == _commands_and_errors([stream])


@budget(300)
@given(stream=usm.garbage_bytes(max_size=700))
def test_framer_holds_at_most_a_line_and_reports_each_bad_line_once(stream: bytes) -> None:
    used, frames = decode_all(stream)
    rest = stream[used:]
    # What is held is an unterminated line, or the CR that ended the last one.
    assert b"\n" not in rest and b"\r" not in rest[1:]
    # The model: CR LF, a lone CR or LF ends a line; empty lines give no frame.
    *lines, _ = re.split(rb"\r\n|\r|\n", stream)
    lines = [line for line in lines if line]
    assert len(frames) == len(lines)
    for body, frame in zip(lines, frames, strict=True):
        if len(body) > MAX_LINE:
            assert frame.kind is FrameKind.OVERRUN
        elif frame.kind is FrameKind.LINE:
            assert frame.text.encode("ascii") == body


@budget(300)
@given(text=st.text(max_size=120) | st.text(alphabet=st.characters(codec="ascii"), max_size=120))
def test_lexer_and_parser_never_raise(text: str) -> None:
    assert isinstance(lex_line(text), tuple)
    for item in parse_line(text):
        assert isinstance(item, ScpiError) or item.id in CommandId


#: commands whose reply reads the error queue or the event register, which garbage fills
_READS_ERRORS = (
    CommandId.ESR,
    CommandId.STB,
    CommandId.SYST_ERR,
    CommandId.SYST_ERR_COUN,
    CommandId.SYST_ERR_ALL,
)


@budget(200)
@given(
    garbage=usm.garbage_line(max_size=400),
    units=st.lists(usm.valid_commands(exclude=_READS_ERRORS), min_size=1, max_size=4),
    data=st.data(),
)
def test_a_valid_line_after_garbage_runs_as_if_alone(
    garbage: bytes, units: list[usm.ScpiText], data: st.DataObject
) -> None:
    line = usm.join_units([u.text for u in units]).encode("ascii") + data.draw(
        st.sampled_from([b"\n", b"\r\n", b"\r"])
    )
    alone = RecordingInstrument()
    expected = Interpreter(alone).feed(line)
    noisy = RecordingInstrument()
    interp = Interpreter(noisy)
    replies = b"".join(interp.feed(p) for p in data.draw(usm.chunked(garbage + line)))
    assert replies.endswith(expected)
    assert noisy.commands[len(noisy.commands) - len(alone.commands) :] == alone.commands
    # What reaches the instrument: all but the protocol layer's own commands and the
    # MIN|MAX|DEF queries it answers from the command table.
    assert [
        u.command
        for u in units
        if u.command.id not in _LOCAL
        and not (u.command.query and u.command.args and isinstance(u.command.args[0], Limit))
    ] == alone.commands


_LOCAL = LOCAL_COMMANDS


def _run(make, stream: bytes, pieces: list[bytes]) -> tuple[bytes, list[tuple[int, str]], int]:
    _, interp = make()
    replies = b"".join(interp.feed(p) for p in pieces)
    assert interp.buffered <= MAX_LINE + 2
    return replies, interp.error_queue.pop_all(), interp.status.esr


@budget(60)
@given(stream=_LINES, data=st.data())
def test_engine_behind_the_interpreter_sees_the_same_in_any_chunking(
    engine_interpreter, stream: bytes, data: st.DataObject
) -> None:
    whole = _run(engine_interpreter, stream, [stream])
    assert _run(engine_interpreter, stream, data.draw(usm.chunked(stream))) == whole
    replies, errors, _ = whole
    assert replies == b"" or replies.endswith(b"\n")
    assert all(0x20 <= b < 0x7F for b in replies.replace(b"\n", b""))
    # A firmware failure is caught as error 100; none may happen.
    assert 100 not in [code for code, _ in errors], errors
    assert len(errors) <= 16
