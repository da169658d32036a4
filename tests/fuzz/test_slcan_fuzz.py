"""The SLCAN adapter of ``serve --can slcan`` under Hypothesis: no exception escapes, one
well-formed reply per command, a refused command (BEL) changes nothing.

The stream properties are the ``slcan`` target of ``tools/fuzz_protocol.py``: the bytes
fed command by command and in any chunking to adapters wired to the CAN bench (over
real engines) as serve wires them must give the same replies, adapter state, bench
counters and brake, and the frames the bench broadcasts are printable lines. The
short runs are in the default suite; the ``fuzz``-marked ones are the deep budget.
"""

from __future__ import annotations

import re
import time
from collections.abc import Iterator
from typing import Any

import can
import pytest
import serial
from hypothesis import given
from hypothesis import strategies as st

from tests.fuzz.profiles import budget
from tests.fuzz.test_control_port_fuzz import LIVE_TIMEOUT_S, LiveServe
from tests.tool_module import load_tool
from usmdrive import params
from usmdrive.bench.can.messages import BRAKE_CMD, load_database
from usmdrive.bench.can.slcan import BITRATES, ERROR, SlcanAdapter
from usmdrive.testing import strategies as usm

TOOL = load_tool("fuzz_protocol")
PUBLISHED = params.load()

_HEX = "0123456789ABCDEFabcdef"


@st.composite
def frame_command(draw: st.DrawFn) -> bytes:
    """A transmit command, well formed or off by a little (id, length or data)."""
    kind = draw(st.sampled_from("tTrR"))
    width = 8 if kind in "TR" else 3
    ident = draw(st.text(_HEX, min_size=width - 1, max_size=width + 1))
    dlc = draw(st.sampled_from("0123456789AX"))
    size = 2 * int(dlc) if dlc.isdigit() and kind in "tT" else 0
    data = draw(st.text(_HEX + "GZ ", min_size=max(0, size - 1), max_size=size + 1))
    return (kind + ident + dlc + data).encode("ascii")


COMMANDS = st.one_of(
    frame_command(),
    st.sampled_from(TOOL.SLCAN_COMMANDS),
    st.sampled_from(sorted(BITRATES)).map(lambda n: b"S" + n.encode()),
    st.binary(max_size=12).map(lambda b: b.replace(b"\r", b"")),
    st.just(b"t" * 70),  # beyond the 64 characters kept
)
STREAM = st.lists(st.tuples(COMMANDS, st.sampled_from([b"\r", b"\r\n", b"\n\r"])), max_size=20).map(
    lambda cs: b"".join(c + end for c, end in cs)
)


def _stream_property(stream: bytes, pieces: list[bytes]) -> None:
    TOOL.fuzz_slcan(PUBLISHED, stream, pieces)


@budget(30)
@given(data=st.data())
def test_any_command_stream_in_any_chunking(data: st.DataObject) -> None:
    stream = data.draw(STREAM)
    _stream_property(stream, data.draw(usm.chunked(stream)))


@pytest.mark.fuzz
@budget(30, deep_run=True)
@given(data=st.data())
def test_any_command_stream_in_any_chunking_deep(data: st.DataObject) -> None:
    stream = data.draw(STREAM)
    _stream_property(stream, data.draw(usm.chunked(stream, max_pieces=40)))


@budget(40)
@given(stream=st.binary(max_size=300), data=st.data())
def test_any_bytes_in_any_chunking(stream: bytes, data: st.DataObject) -> None:
    _stream_property(stream, data.draw(usm.chunked(stream)))


def _adapter_state(adapter: SlcanAdapter) -> tuple:
    return (
        adapter.is_open,
        adapter.listen_only,
        adapter.timestamps,
        adapter.bitrate,
        adapter.btr,
        len(adapter.inbox),
    )


@budget(100)
@given(opened=st.sampled_from([b"", b"O\r", b"L\r"]), command=COMMANDS)
def test_a_refused_command_changes_nothing_and_an_accepted_frame_is_the_one_sent(
    opened: bytes, command: bytes
) -> None:
    adapter = SlcanAdapter()
    adapter.feed(opened)
    before = _adapter_state(adapter)
    reply = adapter.feed(command + b"\r")
    assert reply.endswith((b"\r", ERROR)) and reply.count(b"\r") + reply.count(ERROR) == 1
    if reply == ERROR:
        assert _adapter_state(adapter) == before
    elif reply in (b"z\r", b"Z\r"):
        (frame,) = adapter.inbox
        text = command.decode("ascii")
        width = 8 if text[0] in "TR" else 3
        assert frame.arbitration_id == int(text[1 : 1 + width], 16)
        assert frame.is_extended_id == (text[0] in "TR")
        assert frame.is_remote_frame == (text[0] in "rR")
        assert frame.dlc == int(text[1 + width])
        assert bytes(frame.data) == bytes.fromhex(text[2 + width :])
        assert opened == b"O\r"  # only an open channel that may send takes frames


def test_the_tool_runs_the_slcan_target_by_its_selector_byte() -> None:
    harness = TOOL.Harness(None)
    selector = TOOL.TARGETS.index("slcan")
    harness(bytes([selector, 0]) + b"O\rt1232AABB\rF\r")
    assert harness.runs == 1
    replies = TOOL.fuzz_slcan(PUBLISHED, b"V\rO\rX\r", [b"V", b"\rO\rX", b"\r"])
    assert replies == b"V1001\r\r\a"


#: one reply of the adapter: up to its CR, or a BEL
_REPLY = re.compile(rb"[^\r\a]*\r|\a")


@pytest.fixture(scope="module")
def live_slcan(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[LiveServe, Any]]:
    serve = LiveServe(tmp_path_factory.mktemp("slcan-fuzz"), "--can", "slcan", printed=2)
    adapter = serial.Serial(serve.ports[1], 115200, timeout=LIVE_TIMEOUT_S)
    yield serve, adapter
    adapter.close()
    assert serve.close() == 0


def _replies(adapter: Any, count: int) -> list[bytes]:
    """Read ``count`` replies (virtual time stands still: the bench broadcasts nothing)."""
    buf = b""
    while len(_REPLY.findall(buf)) < count:
        chunk = adapter.read(1)
        assert chunk, f"{len(_REPLY.findall(buf))} of {count} replies: {buf[-80:]!r}"
        buf += chunk + adapter.read(adapter.in_waiting)
    replies = _REPLY.findall(buf)
    assert len(replies) == count and b"".join(replies) == buf, buf[-80:]
    return replies


@budget(8)
@given(stream=st.one_of(STREAM, st.binary(max_size=300)))
def test_a_live_slcan_port_replies_once_per_command_and_serves_on(
    live_slcan, stream: bytes
) -> None:
    serve, adapter = live_slcan
    # The CR ends any partial command; C and V close the channel and mark the end.
    adapter.write(stream + b"\rC\rV\r")
    replies = _replies(adapter, stream.count(b"\r") + 3)
    assert replies[-2:] == [b"\r", b"V1001\r"]
    serve.assert_alive()


def test_python_can_drives_the_bench_after_fuzzing(live_slcan) -> None:
    # Runs after the live fuzz above (same module server): a user's client still works.
    serve, adapter = live_slcan
    adapter.write(b"\x00\xff" * 40 + b"\rt12\r")
    assert _replies(adapter, 2) == [b"\a", b"\a"]
    adapter.close()  # python-can is now the adapter's only reader
    brake = load_database().get_message_by_name(BRAKE_CMD)
    bus = can.Bus(interface="slcan", channel=serve.ports[1], bitrate=500000, sleep_after_open=0)
    try:
        data = brake.encode({"BrakeSetpoint": 0.25}, strict=False)
        bus.send(can.Message(arbitration_id=brake.frame_id, data=data, is_extended_id=False))
        deadline = time.monotonic() + LIVE_TIMEOUT_S
        while float(serve.host_query("LOAD:TORQ?")) != 0.25 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert float(serve.host_query("LOAD:TORQ?")) == 0.25
    finally:
        bus.shutdown()
    serve.assert_alive()
