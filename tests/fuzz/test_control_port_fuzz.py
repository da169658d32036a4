"""The control port (``serve --control``) under Hypothesis: no exception escapes, a bad
command gets its SCPI error and changes nothing, numbers parse as on the host port.

The stream properties are the ``control`` target of ``tools/fuzz_protocol.py`` (one
check, two fuzzers): the bytes fed line by line and in any chunking to control
interpreters over real engines' faults must give the same replies, queue and faults,
printable reply lines, a bounded queue, and no change from a refused one-command line.
The short runs are in the default suite; the ``fuzz``-marked ones are the deep budget.
"""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from collections.abc import Iterator
from decimal import Decimal
from pathlib import Path
from typing import Any

import pytest
import serial
from hypothesis import example, given
from hypothesis import strategies as st

from tests.fuzz.profiles import budget
from tests.tool_module import load_tool
from usmdrive import params
from usmdrive.faults import FaultKind, SupplySag
from usmdrive.faults.control import FAULT_NAMES, NUMBERS, SPECS, ControlInterpreter, Op
from usmdrive.protocol import ScpiError, parse_line
from usmdrive.sim import ClockKind, Engine
from usmdrive.testing import strategies as usm
from usmdrive.testing.plugin import stop_process

TOOL = load_tool("fuzz_protocol")
#: the FAULT:INJect header
INJECT = next(spec.header for spec in SPECS if spec.op is Op.INJ)
PUBLISHED = params.load()

#: the faults that take a number, and where it goes among their arguments (first)
NUMBERED = sorted(NUMBERS, key=lambda kind: kind.value)
#: the faults that take nothing or keywords only, with one valid argument list each
KEYWORDED = {
    FaultKind.SENSOR_NACK: "STAT",
    FaultKind.SENSOR_FROZEN: "ROT",
    FaultKind.I2C_STUCK: "",
    FaultKind.BRIDGE_SHORT: "AP",
    FaultKind.GROUP_OPEN: "B",
    FaultKind.ROTOR_JAM: "",
}


def fault_name(kind: FaultKind) -> st.SearchStrategy[str]:
    """A fault's name in any accepted spelling (short or long words, any case)."""
    return usm.header_spelling(FAULT_NAMES[kind], absolute=False)


@st.composite
def valid_injection(draw: st.DrawFn) -> tuple[str, FaultKind, float | None]:
    """``FAULT:INJ`` of a fault with a valid argument; the number it must hold (if any)."""
    head = draw(usm.header_spelling(INJECT))
    kind = draw(st.sampled_from([*NUMBERED, *KEYWORDED]))
    name = draw(fault_name(kind))
    if kind in NUMBERS:
        text, value = draw(usm.parameter_values(NUMBERS[kind]))
        return f"{head} {name},{text}", kind, float(value)
    arg = KEYWORDED[kind]
    return f"{head} {name}" + (f",{arg}" if arg else ""), kind, None


#: numeric arguments beyond every fault's range (-222 on both ports)
OUT_OF_RANGE = st.one_of(
    st.sampled_from(
        [
            "1E+999999999",
            "-1e999999999",
            "1e99999999999999999999999",
            "9" * 200,
            "-" + "9" * 200,
        ]
    ),
    st.integers(6, 999999999).map(lambda e: f"1e{e}"),
)
#: arguments that are no acceptable number (wrong suffix, string, malformed, keyword);
#: the code expected is the one the host port gives the same text
MALFORMED = st.sampled_from(
    [
        "9 NM",
        "9 DEG",
        "9 FOO",
        "1 KV",
        "1e",
        "'9'",
        '"9"',
        "#2ab",
        "9.5.3",
        "--1",
        "1e+-3",
        "+",
        ".",
        "STAT",
        "ON",
        "NAN",
        "INF",
    ]
)


def host_code(text: str) -> int:
    """The error the host port gives ``text`` as a number (``*ESE``: no unit, no range
    the texts of MALFORMED could reach)."""
    (error,) = parse_line(f"*ESE {text}")
    assert isinstance(error, ScpiError), error
    return error.code


BAD_NUMBERS = st.one_of(
    st.tuples(OUT_OF_RANGE, st.just(-222)),
    MALFORMED.map(lambda text: (text, host_code(text))),
    st.just(("DEF", -224)),  # no fault argument has a default
)


def _port() -> tuple[Engine, ControlInterpreter, list[str]]:
    engine = Engine(PUBLISHED, ClockKind.VIRTUAL)
    log: list[str] = []
    return engine, ControlInterpreter(engine.faults, engine.time, on_change=log.append), log


def _control_lines(max_lines: int) -> st.SearchStrategy[bytes]:
    line = st.one_of(
        valid_injection().map(lambda t: t[0]),
        st.tuples(st.sampled_from(NUMBERED).flatmap(fault_name), BAD_NUMBERS).map(
            lambda t: f"FAULT:INJ {t[0]},{t[1][0]}"
        ),
        st.sampled_from(
            [
                "FAULT:LIST?",
                "FAULT:COUN?",
                "SYST:ERR?",
                "*OPC?",
                "*CLS",
                "FAULT:CLE ALL",
                "FAULT:CLE SUPP:SAG",
                "FAULT:CLE RES:JUMP,BOTH",
                "*IDN?",
                "SYST:TIME?",
                "FAULT:INJ",
                "FAULT:CLE SENS:NACK,STAT",
            ]
        ),
    ).map(lambda text: text.encode("ascii"))
    joined = st.lists(line, min_size=1, max_size=3).map(b";".join)
    ended = st.tuples(joined, st.sampled_from([b"\n", b"\r\n"])).map(b"".join)
    return st.lists(st.one_of(ended, usm.garbage_line(max_size=80)), max_size=max_lines).map(
        b"".join
    )


def _stream_property(stream: bytes, pieces: list[bytes]) -> None:
    TOOL.fuzz_control_port(PUBLISHED, stream, pieces)


@budget(25)
@given(data=st.data())
def test_any_stream_in_any_chunking(data: st.DataObject) -> None:
    stream = data.draw(_control_lines(8))
    _stream_property(stream, data.draw(usm.chunked(stream)))


@pytest.mark.fuzz
@budget(40, deep_run=True)
@given(data=st.data())
def test_any_stream_in_any_chunking_deep(data: st.DataObject) -> None:
    stream = data.draw(_control_lines(16))
    _stream_property(stream, data.draw(usm.chunked(stream, max_pieces=40)))


@budget(60)
@given(stream=usm.garbage_bytes(max_size=400), data=st.data())
def test_garbage_in_any_chunking(stream: bytes, data: st.DataObject) -> None:
    _stream_property(stream, data.draw(usm.chunked(stream)))


@budget(40)
@given(injection=valid_injection())
def test_a_valid_injection_holds_the_number_the_host_parser_reads(injection) -> None:
    line, kind, value = injection
    engine, control, log = _port()
    assert control.feed(line.encode("ascii") + b"\n") == b""
    assert control.error_queue.pop_all() == []
    (fault,) = engine.faults.active()
    assert fault.kind is kind
    if value is not None:
        held = getattr(fault, dataclasses.fields(fault)[0].name)
        assert held == value
    assert log == [f"inject {fault.describe()}"]


@budget(50)
@given(kind=st.sampled_from(NUMBERED), bad=BAD_NUMBERS, data=st.data())
def test_a_bad_number_gets_the_host_ports_code_and_changes_nothing(
    kind, bad, data: st.DataObject
) -> None:
    text, code = bad
    engine, control, log = _port()
    engine.faults.inject(SupplySag(10.0))
    name = data.draw(fault_name(kind))
    assert control.feed(f"FAULT:INJ {name},{text}\n".encode("ascii")) == b""
    assert [c for c, _ in control.error_queue.pop_all()] == [code]
    assert engine.faults.active() == (SupplySag(10.0),)
    assert log == []


@budget(40)
@given(kind=st.sampled_from(NUMBERED), exponent=st.integers(0, 999999999), data=st.data())
def test_a_number_in_any_exponent_is_a_reply_not_a_crash(
    kind, exponent: int, data: st.DataObject
) -> None:
    mantissa = data.draw(
        st.decimals(
            allow_nan=False,
            allow_infinity=False,
            places=3,
            min_value=Decimal(-1000),
            max_value=Decimal(1000),
        )
    )
    sign = data.draw(st.sampled_from(["", "+", "-"]))
    suffixes = ["", *sorted(NUMBERS[kind].unit.suffixes)] if NUMBERS[kind].unit else [""]
    suffix = data.draw(st.sampled_from(suffixes))
    text = f"{mantissa}e{sign}{exponent} {suffix}".strip()
    _, control, _ = _port()
    assert control.feed(f"FAULT:INJ {FAULT_NAMES[kind].short_form()},{text}\n".encode()) == b""
    codes = [c for c, _ in control.error_queue.pop_all()]
    assert codes in ([], [-222])


def test_the_tool_runs_the_control_target_by_its_selector_byte() -> None:
    harness = TOOL.Harness(None)
    selector = TOOL.TARGETS.index("control")
    harness(bytes([selector, 0]) + b"FAULT:INJ SUPP:SAG,1E+999999999;SYST:ERR?\n")
    assert harness.runs == 1
    replies = TOOL.fuzz_control_port(PUBLISHED, b"SYST:ERR?\n", [b"SYST:E", b"RR?\n"])
    assert replies == b'0,"No error"\n'


class LiveServe:
    """``usmdrive serve --clock virtual`` with extra options, stderr in a file.

    ``ports`` holds the paths serve prints (host port first), plus ``control`` when
    ``--control`` was asked for.
    """

    def __init__(self, tmp_path: Path, *options: str, printed: int = 1) -> None:
        self.stderr_path = tmp_path / "serve-stderr.txt"
        with self.stderr_path.open("w") as stderr:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual", *options],
                stdout=subprocess.PIPE,
                stderr=stderr,
                text=True,
                cwd=tmp_path,
            )
        assert self.proc.stdout is not None
        self.ports = [self.proc.stdout.readline().strip() for _ in range(printed)]
        if not all(self.ports):
            stop_process(self.proc)
            raise RuntimeError(f"serve did not start: {self.stderr_path.read_text()}")
        self.host = serial.Serial(self.ports[0], 115200, timeout=LIVE_TIMEOUT_S)

    def host_query(self, line: str) -> str:
        self.host.write(line.encode("ascii") + b"\n")
        reply = self.host.readline()
        assert reply.endswith(b"\n"), (line, reply)
        return reply.decode("ascii").rstrip("\n")

    def assert_alive(self) -> None:
        """The server still runs, answers its host, and wrote no traceback."""
        assert self.proc.poll() is None, self.stderr_path.read_text()[-3000:]
        assert self.host_query("*IDN?").startswith("usmdrive,USM-DV emulator,")
        assert "Traceback" not in self.stderr_path.read_text()

    def close(self) -> int:
        self.host.close()
        stop_process(self.proc, 20.0)
        return self.proc.returncode


#: a reply wait on a live port, s
LIVE_TIMEOUT_S = 20.0
#: a fault line no drawn stream holds: its listing marks the end of a stream's replies
SENTINEL = b"FAULT:CLE ALL;FAULT:INJ RES:JUMP,1234.5678,ROT;FAULT:LIST?;FAULT:CLE ALL;*CLS\n"


@pytest.fixture(scope="module")
def live_control(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServe, Any]]:
    tmp = tmp_path_factory.mktemp("control-fuzz")
    serve = LiveServe(tmp, "--control", str(tmp / "usm-control"))
    control = serial.Serial(str(tmp / "usm-control"), 115200, timeout=LIVE_TIMEOUT_S)
    yield serve, control
    control.close()
    assert serve.close() == 0


@budget(8)
@given(stream=st.one_of(_control_lines(6), usm.garbage_bytes(max_size=300)))
@example(stream=b"FAULT:INJ SUPP:SAG,1E+999999999;FAULT:INJ RES:JUMP,1e999999 KHZ")
def test_a_live_control_port_answers_after_any_stream(live_control, stream: bytes) -> None:
    serve, control = live_control
    control.write(stream + b"\n" + SENTINEL)  # the LF ends any partial line of the stream
    while True:
        line = control.readline()
        assert line.endswith(b"\n"), f"no sentinel after {stream!r}"
        if line == b'"RES:JUMP,1234.5678,ROT"\n':
            break
    control.write(b"FAULT:COUN?;SYST:ERR?\n")
    assert control.readline() == b'0;0,"No error"\n'  # one response message
    serve.assert_alive()
