"""The interpreter: replies, local commands, error queue and status through the wire."""

from __future__ import annotations

import enum
import logging
import math
from collections.abc import Callable

import numpy as np
import pytest
from protocol_fakes import FakeInstrument

from usmdrive.modes import Direction, Mode
from usmdrive.protocol import Command, CommandId, Instrument, Interpreter, ScpiError, Vibrator

Codes = Callable[[], list[int]]


def test_fake_instrument_satisfies_the_protocol(instrument: FakeInstrument) -> None:
    assert isinstance(instrument, Instrument)


def test_set_commands_reach_the_instrument_and_reply_nothing(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    out = interp.feed(b"FREQ 47.5kHz;PHAS 30 DEG;VOLT 300 V;MODE DUAL;DIR REV\n")
    assert out == b""
    assert instrument.commands == [
        Command(CommandId.FREQ, False, (47500.0,)),
        Command(CommandId.PHAS, False, (30.0,)),
        Command(CommandId.VOLT, False, (300.0,)),
        Command(CommandId.MODE, False, (Mode.DUAL,)),
        Command(CommandId.DIR, False, (Direction.REV,)),
    ]
    assert codes() == []


def test_one_response_message_per_line_units_in_order(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    # IEEE 488.2 section 8.4: the queries of one line reply one message, units by ';'.
    instrument.replies = {
        CommandId.FREQ: 47505.93824228029,
        CommandId.MODE: Mode.DIFF,
        CommandId.OUTP: True,
        CommandId.SYST_OVER: 3,
    }
    assert interp.feed(b"FREQ?;MODE?\nOUTP?;SYST:OVER?\r\n") == b"47505.93824228029;DIFF\n1;3\n"


def test_a_query_that_errors_contributes_no_unit(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    instrument.replies = {CommandId.MEAS_SPE: 25.5, CommandId.MEAS_POW: 0.5}
    assert interp.feed(b"MEAS:SPE?;FOO?;:MEAS:POW?\n") == b"25.5;0.5\n"
    assert interp.feed(b"FOO?;BAR?\n") == b""  # no unit: no message, not an empty line
    assert interp.feed(b"FREQ 47000;PHAS 10\n") == b""
    assert codes() == [-113, -113, -113]


def test_partial_lines_are_kept_until_their_lf(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    instrument.replies = {CommandId.IDN: "ACME,USM-DRIVE,0,0.1.0"}
    assert interp.feed(b"*ID") == b""
    assert interp.buffered == 3
    assert interp.feed(b"N?") == b""
    assert interp.feed(b"\n*IDN?\n*I") == b"ACME,USM-DRIVE,0,0.1.0\n" * 2
    assert interp.buffered == 2
    interp.discard_input()
    assert interp.buffered == 0
    assert interp.feed(b"DN?\n") == b""  # "DN?" is no command


def test_idn_and_rst_go_to_the_instrument(interp: Interpreter, instrument: FakeInstrument) -> None:
    interp.feed(b"*RST;*IDN?\n")
    assert [c.id for c in instrument.commands] == [CommandId.RST, CommandId.IDN]


def test_local_commands_never_reach_the_instrument(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    out = interp.feed(b"*CLS;*ESE 4;*ESE?;*SRE 4;*SRE?;*ESR?;*STB?;*OPC?;*OPC;*WAI;SYST:VERS?\n")
    assert out == b"4;4;0;16;1;1999.0\n"  # *STB?: MAV, replies wait
    assert instrument.commands == []


def test_syst_err_pops_oldest_first_then_no_error(interp: Interpreter) -> None:
    interp.feed(b"FOO\nFREQ 1\n")
    assert interp.feed(b"SYST:ERR?\n") == b'-113,"Undefined header"\n'
    assert interp.feed(b"SYSTEM:ERROR:NEXT?\n") == b'-222,"Data out of range"\n'
    assert interp.feed(b"SYST:ERR?\n") == b'0,"No error"\n'


def test_error_count_and_all(interp: Interpreter) -> None:
    assert interp.feed(b"SYST:ERR:ALL?\n") == b'0,"No error"\n'
    interp.feed(b"FOO;FREQ\n")
    assert interp.feed(b"SYST:ERR:COUN?\n") == b"2\n"
    assert interp.feed(b"SYST:ERR:ALL?\n") == b'-113,"Undefined header",-109,"Missing parameter"\n'
    assert interp.feed(b"SYST:ERR:COUN?\n") == b"0\n"


def test_query_that_errors_replies_nothing_and_the_chain_goes_on(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    instrument.replies = {CommandId.MODE: Mode.STAT}
    assert interp.feed(b"FOO?;MEAS:SPE? 1;:MODE?\n") == b"STAT\n"
    assert codes() == [-113, -108]


def test_query_interrupted(interp: Interpreter, instrument: FakeInstrument, codes: Codes) -> None:
    instrument.replies = {CommandId.IDN: "ACME,X,1,2", CommandId.SYST_TIME: 1.5}
    assert interp.feed(b"FREQ?*IDN?\n") == b"ACME,X,1,2\n"
    assert interp.feed(b"MEAS:SPE?SYST:TIME?\n") == b"1.5\n"
    assert [c.id for c in instrument.commands] == [CommandId.IDN, CommandId.SYST_TIME]
    assert codes() == [-410, -410]


def test_execution_error_from_instrument(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    instrument.failures[CommandId.SYST_STEP] = ScpiError(-221)
    instrument.replies = {CommandId.SYST_TIME: 0.0}
    assert interp.feed(b"SYST:STEP 0.5;TIME?\n") == b"0.0\n"
    assert interp.feed(b"SYST:ERR?\n") == b'-221,"Settings conflict"\n'
    assert interp.feed(b"*ESR?\n") == str(128 | 16).encode() + b"\n"
    assert codes() == []


def test_failing_query_replies_nothing(interp: Interpreter, instrument: FakeInstrument) -> None:
    instrument.failures[CommandId.MEAS_CURR] = ScpiError(102, "Current sensor not answering")
    assert interp.feed(b"MEAS:CURR? ROT;*OPC?\n") == b"1\n"
    assert instrument.commands == [Command(CommandId.MEAS_CURR, True, (Vibrator.ROT,))]
    assert interp.feed(b"SYST:ERR?\n") == b'102,"Current sensor not answering"\n'


@pytest.mark.parametrize(
    "failure", [ZeroDivisionError("x"), RuntimeError(), KeyError("k"), ValueError("v")]
)
def test_non_scpi_exception_becomes_error_100(
    interp: Interpreter,
    instrument: FakeInstrument,
    codes: Codes,
    failure: Exception,
    caplog: pytest.LogCaptureFixture,
) -> None:
    instrument.failures[CommandId.FREQ] = failure
    with caplog.at_level(logging.WARNING):
        assert interp.feed(b"FREQ?;FREQ 47000;*OPC?\n") == b"1\n"
    assert codes() == [100, 100]
    assert "error 100" in caplog.text


def test_failing_device_errors_call_is_contained(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    def broken() -> list[tuple[int, str]]:
        raise OSError("bus")

    instrument.device_errors = broken  # type: ignore[method-assign]
    assert interp.feed(b"*OPC?\n") == b"1\n"
    assert 100 in codes()


class _Bad(enum.Enum):
    X = 1


@pytest.mark.parametrize(
    ("value", "text"),
    [
        (47500, b"47500"),
        (47500.0, b"47500.0"),
        (0.1, b"0.1"),
        (-2.5e-7, b"-2.5e-07"),
        (1e22, b"1e+22"),
        (True, b"1"),
        (False, b"0"),
        (np.bool_(True), b"1"),
        (np.int64(7), b"7"),
        (np.float64(47505.93824228029), b"47505.93824228029"),
        (np.float32(0.5), b"0.5"),
        (math.inf, b"9.9e37"),
        (-math.inf, b"-9.9e37"),
        (math.nan, b"9.91e37"),
        (Mode.DUAL, b"DUAL"),
        (Direction.FWD, b"FWD"),
        (_Bad.X, b"1"),
        ("ACME,USM,1,0.1", b"ACME,USM,1,0.1"),
        ((1, 2.5, Mode.ROT), b"1,2.5,ROT"),
    ],
)
def test_reply_formatting(
    interp: Interpreter, instrument: FakeInstrument, value: object, text: bytes
) -> None:
    instrument.replies = {CommandId.MEAS_SPE: value}
    assert interp.feed(b"MEAS:SPE?\n") == text + b"\n"


def test_float_replies_round_trip_exactly(interp: Interpreter, instrument: FakeInstrument) -> None:
    rng = np.random.default_rng(7)
    for value in rng.normal(0.0, 1e4, 200):
        instrument.replies = {CommandId.MEAS_FREQ: float(value)}
        assert float(interp.feed(b"MEAS:FREQ?\n")) == float(value)


@pytest.mark.parametrize(
    "value", [None, [1, 2], {"a": 1}, "two\nlines", "caf\u00e9", "a;b", (), object()]
)
def test_unformattable_reply_is_error_100_and_no_reply(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes, value: object
) -> None:
    instrument.replies = {CommandId.MEAS_SPE: value}
    assert interp.feed(b"MEAS:SPE?\n") == b""
    assert codes() == [100]


def test_set_command_return_value_is_ignored(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    class Chatty(FakeInstrument):
        def execute(self, command: Command) -> object | None:
            super().execute(command)
            return "ignored"

    chatty = Interpreter(Chatty())
    assert chatty.feed(b"FREQ 47000\n") == b""


def test_limit_queries_are_answered_from_the_table(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    out = interp.feed(
        b"FREQ? MIN;FREQ? MAX;FREQ? DEF;PHAS? MIN;VOLT? DEF;OUTP:RAMP? DEF;:LOAD:TORQ? MAX\n"
    )
    assert out == b"40000.0;60000.0;47500.0;-180.0;300.0;0.1;2.0\n"
    assert instrument.commands == []


def test_overrun_and_invalid_lines(
    interp: Interpreter, instrument: FakeInstrument, codes: Codes
) -> None:
    assert interp.feed(b"FREQ " + b"1" * 300 + b"\nMODE \xffDUAL\nFREQ 47000\n") == b""
    assert instrument.commands == [Command(CommandId.FREQ, False, (47000.0,))]
    assert codes() == [-363, -101]


def test_custom_max_line(instrument: FakeInstrument) -> None:
    small = Interpreter(instrument, max_line=8)
    assert small.feed(b"*OPC?\n*OPC?;*OPC?\n") == b"1\n"
    assert small.error_queue.pop()[0] == -363
    with pytest.raises(ValueError, match="max_line"):
        Interpreter(instrument, max_line=0)


def test_huge_chunk_is_framed_in_pieces(interp: Interpreter) -> None:
    out = interp.feed(b"*OPC?\n" * 5000 + b"X" * 100_000)
    assert out == b"1\n" * 5000
    assert interp.buffered <= 258


# --- device errors -------------------------------------------------------------------


def test_device_errors_are_drained_before_each_line(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    instrument.raised = [(101, "Overcurrent trip")]
    interp.feed(b"FOO\n")
    assert interp.feed(b"SYST:ERR?;ERR?\n") == (b'101,"Overcurrent trip";-113,"Undefined header"\n')


def test_device_errors_are_drained_on_syst_err(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    interp.feed(b"*ESR?\n")
    instrument.raised = [(104, "Rotor stalled")]

    # Raised between two commands of one line: SYST:ERR? still sees it.
    def raise_midline(command: Command) -> object | None:
        instrument.raised = [(103, "Bridge supply off")]
        return None

    instrument.execute = raise_midline  # type: ignore[method-assign]
    assert interp.feed(b"OUTP ON;:SYST:ERR?;:SYST:ERR?\n") == (
        b'104,"Rotor stalled";103,"Bridge supply off"\n'
    )
    assert interp.feed(b"*ESR?\n") == b"8\n"  # DDE


def test_push_device_error(interp: Interpreter) -> None:
    interp.push_device_error(101, "Overcurrent trip")
    interp.push_device_error(0, "ignored")
    assert interp.feed(b"SYST:ERR:COUN?;*STB?\n") == b"1;20\n"  # EAV | MAV
    assert interp.feed(b"SYST:ERR?\n") == b'101,"Overcurrent trip"\n'


def test_error_text_with_quotes_and_control_characters(interp: Interpreter) -> None:
    interp.push_device_error(105, 'say "hi"\n')
    assert interp.feed(b"SYST:ERR?\n") == b'105,"say ""hi""?"\n'


# --- status -------------------------------------------------------------------------------


def test_power_on_bit_then_cleared_by_reading(interp: Interpreter) -> None:
    assert interp.status.esr == 128
    assert interp.feed(b"*ESR?\n") == b"128\n"
    assert interp.feed(b"*ESR?\n") == b"0\n"


@pytest.mark.parametrize(
    ("line", "bit"),
    [
        (b"FOO", 32),
        (b"FREQ 1", 16),
        (b"MODE BOTH", 16),
        (b"FREQ?*OPC?", 4),
        (b"X" * 300, 8),
        (b"FR\x01", 32),
    ],
)
def test_each_error_class_sets_its_esr_bit(interp: Interpreter, line: bytes, bit: int) -> None:
    interp.feed(b"*ESR?\n")
    interp.feed(line + b"\n")
    assert interp.feed(b"*ESR?\n") == str(bit).encode() + b"\n"


def test_opc_sets_bit_0(interp: Interpreter) -> None:
    interp.feed(b"*ESR?\n*OPC\n")
    assert interp.feed(b"*ESR?\n") == b"1\n"


def test_status_byte_summary_bits(interp: Interpreter) -> None:
    interp.feed(b"*CLS\n")
    assert interp.feed(b"*STB?\n") == b"0\n"
    interp.feed(b"FOO\n")  # CME in ESR, one error queued
    assert interp.feed(b"*STB?\n") == b"4\n"
    interp.feed(b"*ESE 32\n")
    assert interp.feed(b"*STB?\n") == b"36\n"  # EAV | ESB
    interp.feed(b"*SRE 32\n")
    assert interp.feed(b"*STB?\n") == b"100\n"  # EAV | ESB | MSS
    assert interp.feed(b"*OPC?;*STB?\n") == b"1;116\n"  # MAV: a reply of this line waits
    interp.feed(b"*CLS\n")
    assert interp.feed(b"*STB?;*ESE?;*SRE?\n") == b"0;32;32\n"  # *CLS keeps the masks


def test_sre_bit_6_is_ignored(interp: Interpreter) -> None:
    interp.feed(b"*SRE 255\n")
    assert interp.feed(b"*SRE?\n") == b"191\n"


def test_cls_clears_queue_esr_and_pending_device_errors(
    interp: Interpreter, instrument: FakeInstrument
) -> None:
    interp.feed(b"FOO\nBAR\n")
    instrument.raised = [(101, "Overcurrent trip")]
    assert interp.feed(b"*CLS;SYST:ERR?;*ESR?\n") == b'0,"No error";0\n'


def test_queue_overflow_through_the_wire(interp: Interpreter) -> None:
    interp.feed(b"FOO\n" * 20)
    replies = interp.feed(b"SYST:ERR?\n" * 17).decode().splitlines()
    assert replies[:15] == ['-113,"Undefined header"'] * 15
    assert replies[15] == '-350,"Queue overflow"'
    assert replies[16] == '0,"No error"'


def test_bigger_queue(instrument: FakeInstrument) -> None:
    big = Interpreter(instrument, queue_size=32)
    big.feed(b"FOO\n" * 40)
    assert big.feed(b"SYST:ERR:COUN?\n") == b"32\n"


def test_on_frame_sees_every_framed_line_once_in_order() -> None:
    from protocol_fakes import FakeInstrument

    from usmdrive.protocol import Interpreter

    seen = []
    interp = Interpreter(FakeInstrument(), on_frame=lambda f: seen.append((f.kind.name, f.text)))
    interp.feed(b"*IDN?\nFR")
    interp.feed(b"EQ 1\n" + b"X" * 300 + b"\n\xff\n")
    assert [text for kind, text in seen if kind == "LINE"] == ["*IDN?", "FREQ 1"]
    assert [kind for kind, _ in seen][2:] == ["OVERRUN", "INVALID"]


def test_a_semicolon_inside_an_error_text_stays_in_its_unit(interp: Interpreter) -> None:
    from usmdrive.host.replies import split_units

    interp.push_device_error(105, "frozen; check the sensor")
    message = interp.feed(b"SYST:ERR?;*OPC?\n")
    assert message == b'105,"frozen; check the sensor";1\n'
    assert split_units(message.decode().rstrip("\n")) == ['105,"frozen; check the sensor"', "1"]
