"""The SLCAN adapter: the Lawicel commands python-can's slcan interface sends, and the
frames it expects back."""

from __future__ import annotations

import time

import can
import pytest

from usmdrive.bench.can import SlcanAdapter, SlcanBus
from usmdrive.bench.can.slcan import ERROR, FLAG_DATA_OVERRUN, OK
from usmdrive.transport import BackgroundServer


def _open(adapter: SlcanAdapter) -> None:
    assert adapter.feed(b"O\r") == OK


@pytest.mark.parametrize("command, bitrate", [
    (b"S0", 10_000), (b"S4", 125_000), (b"S6", 500_000), (b"S8", 1_000_000), (b"S9", 83_300)])
def test_bitrate_is_set_while_closed(command: bytes, bitrate: int) -> None:
    adapter = SlcanAdapter()
    assert adapter.feed(command + b"\r") == OK
    assert adapter.bitrate == bitrate


def test_the_sequence_python_can_sends_on_open_and_shutdown() -> None:
    adapter = SlcanAdapter()
    # set_bitrate: close, S6, empty data-bitrate code, open; then shutdown: close
    assert adapter.feed(b"C\rS6\r\rO\r") == OK * 4
    assert adapter.is_open and adapter.bitrate == 500_000
    assert adapter.feed(b"C\r") == OK
    assert not adapter.is_open


@pytest.mark.parametrize("command", [b"S6", b"s0314", b"O", b"L", b"Z1"])
def test_configuration_and_reopening_are_refused_while_open(command: bytes) -> None:
    adapter = SlcanAdapter()
    _open(adapter)
    assert adapter.feed(command + b"\r") == ERROR


@pytest.mark.parametrize("command", [b"SA", b"S", b"s031", b"s03G4", b"Y2", b"Q1", b"M00000000",
                                     b"X", b"Z2", b"OX", b"V1"])
def test_unknown_or_malformed_commands_get_bel(command: bytes) -> None:
    assert SlcanAdapter().feed(command + b"\r") == ERROR


def test_btr_registers_are_recorded() -> None:
    adapter = SlcanAdapter()
    assert adapter.feed(b"s031c\r") == OK
    assert adapter.btr == "031C"


def test_version_and_serial_number_parse_as_python_can_reads_them() -> None:
    adapter = SlcanAdapter()
    version = adapter.feed(b"V\r").decode()
    assert (int(version[1:3]), int(version[3:5])) == (10, 1)
    assert adapter.feed(b"N\r") == b"NUSM1\r"


def test_status_flags_report_an_overrun_once_and_only_when_open() -> None:
    adapter = SlcanAdapter()
    assert adapter.feed(b"F\r") == ERROR
    _open(adapter)
    assert adapter.feed(b"F\r") == b"F00\r"
    adapter.note_overrun()
    assert adapter.feed(b"F\r") == f"F{FLAG_DATA_OVERRUN:02X}\r".encode()
    assert adapter.feed(b"F\r") == b"F00\r"


@pytest.mark.parametrize("text, reply, expected", [
    (b"t1002E803", b"z\r", can.Message(arbitration_id=0x100, is_extended_id=False,
                                       data=b"\xe8\x03")),
    (b"t7FF0", b"z\r", can.Message(arbitration_id=0x7FF, is_extended_id=False, data=b"")),
    (b"T1ABCDEF08" + b"00" * 8, b"Z\r",
     can.Message(arbitration_id=0x1ABCDEF0, is_extended_id=True, data=bytes(8))),
    (b"r1232", b"z\r", can.Message(arbitration_id=0x123, is_extended_id=False,
                                   is_remote_frame=True, dlc=2)),
    (b"R000001234", b"Z\r", can.Message(arbitration_id=0x123, is_extended_id=True,
                                        is_remote_frame=True, dlc=4)),
])
def test_frames_from_the_host_reach_the_inbox(text: bytes, reply: bytes,
                                              expected: can.Message) -> None:
    adapter = SlcanAdapter(clock=lambda: 1.5)
    _open(adapter)
    assert adapter.feed(text + b"\r") == reply
    (frame,) = adapter.inbox
    assert frame.equals(expected, timestamp_delta=None)
    assert frame.timestamp == 1.5


@pytest.mark.parametrize("text", [
    b"t1002E8",  # fewer data digits than the length says
    b"t1002E80311",  # more
    b"t1009" + b"00" * 9,  # length over 8
    b"t800" + b"0",  # standard id over 0x7FF
    b"T2000000000",  # extended id over 29 bits
    b"t10",  # too short
    b"t1002G803",  # not hex
    b"r12320",  # data on a remote frame
])
def test_malformed_frames_are_refused(text: bytes) -> None:
    adapter = SlcanAdapter()
    _open(adapter)
    assert adapter.feed(text + b"\r") == ERROR
    assert not adapter.inbox


def test_sending_needs_an_open_channel_that_is_not_listen_only() -> None:
    adapter = SlcanAdapter()
    assert adapter.feed(b"t1000\r") == ERROR
    assert adapter.feed(b"L\r") == OK
    assert adapter.feed(b"t1000\r") == ERROR
    assert not adapter.inbox


def test_commands_split_anywhere_with_crlf_and_an_overlong_line() -> None:
    adapter = SlcanAdapter()
    replies = b"".join(adapter.feed(bytes([b])) for b in b"S6\r\nO\r\nt1000\r")
    assert replies == OK + OK + b"z\r"
    assert adapter.feed(b"t" + b"0" * 200 + b"\rV\r") == ERROR + b"V1001\r"


def test_bus_frames_are_formatted_only_while_open() -> None:
    adapter = SlcanAdapter()
    frame = can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x64\x0a")
    assert adapter.frame_text(frame) == b""
    _open(adapter)
    assert adapter.frame_text(frame) == b"t2002640A\r"
    extended = can.Message(arbitration_id=0x1234567, is_extended_id=True, data=b"\xff")
    assert adapter.frame_text(extended) == b"T012345671FF\r"
    remote = can.Message(arbitration_id=0x12, is_extended_id=False, is_remote_frame=True, dlc=3)
    assert adapter.frame_text(remote) == b"r0123\r"
    assert adapter.frame_text(can.Message(is_error_frame=True)) == b""
    with pytest.raises(can.CanOperationError):
        adapter.frame_text(can.Message(arbitration_id=1, is_fd=True, data=bytes(12)))


def test_time_stamps_are_simulated_milliseconds_modulo_a_minute() -> None:
    adapter = SlcanAdapter()
    assert adapter.feed(b"Z1\rO\r") == OK * 2
    frame = can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x01\x02",
                        timestamp=61.234)
    assert adapter.frame_text(frame) == b"t20020102" + f"{1234:04X}".encode() + b"\r"


def test_open_runs_the_hook() -> None:
    opened = []
    adapter = SlcanAdapter(on_open=lambda: opened.append(True))
    adapter.feed(b"O\rC\rL\r")
    assert opened == [True, True]


def test_bus_side_drops_whole_frames_past_the_backlog_and_flags_it() -> None:
    adapter = SlcanAdapter()
    _open(adapter)
    sent: list[bytes] = []
    bus = SlcanBus(adapter, sent.append, backlog=lambda: sum(map(len, sent)), backlog_limit=25)
    try:
        frame = can.Message(arbitration_id=0x200, is_extended_id=False, data=b"\x01\x02")
        for _ in range(3):
            bus.send(frame)
        assert sent == [b"t20020102\r"] * 2  # 10 bytes each: a third would pass 25
        assert bus.dropped == 1
        assert adapter.feed(b"F\r") == b"F08\r"
        adapter.feed(b"t1000\r")
        assert bus.recv(timeout=0.0).arbitration_id == 0x100
        assert bus.recv(timeout=0.0) is None
    finally:
        bus.shutdown()


def test_python_can_slcan_interface_talks_to_the_adapter_over_a_pty() -> None:
    adapter = SlcanAdapter()
    with BackgroundServer(adapter) as served:
        client = can.Bus(interface="slcan", channel=served.path, bitrate=250_000,
                         sleep_after_open=0, timeout=0.05)
        try:
            assert client.get_version(5.0) == (10, 1)
            assert client.get_serial_number(5.0) == "USM1"
            client.send(can.Message(arbitration_id=0x100, is_extended_id=False,
                                    data=b"\x2c\x01"))
            client.send(can.Message(arbitration_id=0x1FFFFFFF, is_extended_id=True,
                                    data=b"\x01"))
            deadline = 200
            while len(adapter.inbox) < 2 and deadline:
                client.recv(0.02)  # the acks
                deadline -= 1
        finally:
            client.shutdown()
        for _ in range(500):  # the server thread takes the closing "C"
            if not adapter.is_open:
                break
            time.sleep(0.01)
    assert adapter.bitrate == 250_000
    assert [(f.arbitration_id, f.is_extended_id, bytes(f.data)) for f in adapter.inbox] == [
        (0x100, False, b"\x2c\x01"), (0x1FFFFFFF, True, b"\x01")]
    assert not adapter.is_open  # shutdown closed the channel
