"""DriveClient against a scripted drive on a real pty, and over pyserial's loop://."""

from __future__ import annotations

import math

import pytest
import serial
from host_doubles import ScriptedDrive
from tests.fuzz.live import LiveDrive

from usmdrive.errors import UsageError, UsmdriveError
from usmdrive.host import (
    DriveClient,
    DriveConnectionError,
    DriveError,
    DriveProtocolError,
    DriveTimeout,
    Identity,
    Vibrator,
)
from usmdrive.modes import Direction, Mode

# (call, text the drive must receive, canned reply or None for a set command, parsed result)
TYPED_CASES = [
    (
        lambda d: d.idn(),
        "*IDN?",
        "ACME,USM-DRV,0042,1.2.3",
        Identity("ACME", "USM-DRV", "0042", "1.2.3"),
    ),
    (lambda d: d.reset(), "*RST", None, None),
    (lambda d: d.clear_status(), "*CLS", None, None),
    (lambda d: d.opc(), "*OPC?", "1", True),
    (lambda d: d.esr(), "*ESR?", "32", 32),
    (lambda d: d.stb(), "*STB?", "4", 4),
    (lambda d: d.time(), "SYST:TIME?", "1.25e+00", 1.25),
    (lambda d: d.step(0.5), "SYST:STEP 0.5", None, None),
    (lambda d: d.set_power(True), "SYST:POW ON", None, None),
    (lambda d: d.set_power(False), "SYST:POW OFF", None, None),
    (lambda d: d.power(), "SYST:POW?", "0", False),
    (lambda d: d.overruns(), "SYST:OVER?", "3", 3),
    (lambda d: d.set_frequency(47500), "FREQ 47500.0", None, None),
    (lambda d: d.frequency(), "FREQ?", "47499.2", 47499.2),
    (lambda d: d.set_phase(-90), "PHAS -90.0", None, None),
    (lambda d: d.phase(), "PHAS?", "-9.0e+01", -90.0),
    (lambda d: d.set_voltage(300), "VOLT 300.0", None, None),
    (lambda d: d.voltage(), "VOLT?", "300", 300.0),
    (lambda d: d.set_mode(Mode.DIFF), "MODE DIFF", None, None),
    (lambda d: d.set_mode("rot"), "MODE ROT", None, None),
    (lambda d: d.mode(), "MODE?", "DUAL", Mode.DUAL),
    (lambda d: d.set_direction(Direction.REV), "DIR REV", None, None),
    (lambda d: d.direction(), "DIR?", "FWD", Direction.FWD),
    (lambda d: d.set_output(True), "OUTP ON", None, None),
    (lambda d: d.set_output(False), "OUTP OFF", None, None),
    (lambda d: d.output(), "OUTP?", "1", True),
    (lambda d: d.set_ramp(0.1), "OUTP:RAMP 0.1", None, None),
    (lambda d: d.ramp(), "OUTP:RAMP?", "0.1", 0.1),
    (lambda d: d.set_load_torque(0.25), "LOAD:TORQ 0.25", None, None),
    (lambda d: d.load_torque(), "LOAD:TORQ?", "0.25", 0.25),
    (lambda d: d.measure_speed(), "MEAS:SPE?", "-1.234e+02", -123.4),
    (lambda d: d.measure_torque(), "MEAS:TORQ?", "0.3", 0.3),
    (lambda d: d.measure_power(), "MEAS:POW?", "2.5", 2.5),
    (lambda d: d.measure_current(), "MEAS:CURR?", "0.75", 0.75),
    (lambda d: d.measure_current(Vibrator.ROT), "MEAS:CURR? ROT", "0.5", 0.5),
    (lambda d: d.measure_frequency(), "MEAS:FREQ?", "47500", 47500.0),
    (lambda d: d.measure_phase(), "MEAS:PHAS?", "12.5", 12.5),
    (lambda d: d.measure_phase(Vibrator.STAT), "MEAS:PHAS? STAT", "-3", -3.0),
    (lambda d: d.measure_temperature(), "MEAS:TEMP?", "25.0", 25.0),
    (lambda d: d.measure_temperature("rot"), "MEAS:TEMP? ROT", "31.5", 31.5),
    (lambda d: d.measure_voltage(), "MEAS:VOLT?", "300.5", 300.5),
    (lambda d: d.measure_ac_current("ROT"), "MEAS:CURR:AC? ROT", "0.125", 0.125),
]


@pytest.fixture
def scripted_client(drive_on_pty):
    """``scripted_client(replies, errors) -> (client, double)``, closed at teardown."""
    clients: list[DriveClient] = []

    def start(replies=None, errors=None, **options):
        path, double = drive_on_pty(replies, errors)
        clients.append(DriveClient(path, **options))
        return clients[-1], double

    yield start
    for client in clients:
        client.close()


def test_every_typed_method_sends_its_command_and_parses_the_reply(scripted_client) -> None:
    replies = {sent: reply for _, sent, reply, _ in TYPED_CASES if reply is not None}
    client, double = scripted_client(replies)
    for call, sent, _, expected in TYPED_CASES:
        before = len(double.commands)
        result = call(client)
        # Each checked call is the command and then the error-queue query.
        assert double.commands[before:] == [sent, "SYST:ERR?"], sent
        if isinstance(expected, float):
            assert isinstance(result, float), sent
            assert math.isclose(result, expected, rel_tol=1e-12), sent
        else:
            assert result == expected, sent
            assert type(result) is type(expected), sent


def test_every_command_of_the_protocol_table_has_a_typed_method() -> None:
    headers = {sent.split()[0] for _, sent, _, _ in TYPED_CASES}
    protocol_table = {
        "*IDN?",
        "*RST",
        "*CLS",
        "*OPC?",
        "*ESR?",
        "*STB?",
        "SYST:TIME?",
        "SYST:STEP",
        "SYST:POW",
        "SYST:POW?",
        "FREQ",
        "FREQ?",
        "PHAS",
        "PHAS?",
        "VOLT",
        "VOLT?",
        "MODE",
        "MODE?",
        "DIR",
        "DIR?",
        "OUTP",
        "OUTP?",
        "OUTP:RAMP",
        "OUTP:RAMP?",
        "LOAD:TORQ",
        "LOAD:TORQ?",
        "MEAS:SPE?",
        "MEAS:TORQ?",
        "MEAS:POW?",
        "MEAS:CURR?",
        "MEAS:FREQ?",
        "MEAS:PHAS?",
        "MEAS:TEMP?",
        "SYST:OVER?",
    }
    assert protocol_table <= headers


def test_next_error_pops_oldest_first_and_then_no_error(scripted_client) -> None:
    client, double = scripted_client()
    double.queue.extend([(-222, "Data out of range"), (-113, 'Undefined "X"')])
    assert client.next_error() == (-222, "Data out of range")
    assert client.next_error() == (-113, 'Undefined "X"')
    assert client.next_error() == (0, "No error")
    assert double.commands == ["SYST:ERR?"] * 3


def test_non_finite_reply_is_parsed_as_the_scpi_number(scripted_client) -> None:
    client, _ = scripted_client({"MEAS:PHAS?": "9.9e37"})
    assert client.measure_phase() == 9.9e37


def test_set_command_error_raises_with_code_and_drains_the_queue(scripted_client) -> None:
    client, double = scripted_client(errors={"FREQ 70000.0": (-222, "Data out of range")})
    double.errors["FREQ 70000.0"] = (-222, "Data out of range")
    with pytest.raises(DriveError) as info:
        client.set_frequency(70000)
    assert (info.value.code, info.value.text) == (-222, "Data out of range")
    assert isinstance(info.value, UsmdriveError)
    assert client.next_error() == (0, "No error")


def test_erroring_query_raises_its_code_without_waiting_for_a_timeout(scripted_client) -> None:
    # A 30 s timeout: had the client waited for the missing reply, it would raise
    # DriveTimeout (after pytest's own limit), not DriveError.
    client, double = scripted_client(timeout=30.0)
    with pytest.raises(DriveError) as info:
        client.query("BOGUS?")
    assert info.value.code == -113
    assert double.commands == ["BOGUS?", "SYST:ERR?", "SYST:ERR?"]
    assert client.idn is not None


def test_several_queued_errors_are_reported_together(scripted_client) -> None:
    client, double = scripted_client()
    double.errors["VOLT 400.0"] = (-222, "Data out of range")
    client.write("VOLT 400.0", check=False)
    client.write("VOLT 400.0", check=False)
    with pytest.raises(DriveError) as info:
        client.set_voltage(400)
    assert info.value.code == -222
    assert info.value.queued == [(-222, "Data out of range")] * 2
    assert client.next_error() == (0, "No error")


def test_unchecked_calls_send_no_error_query(scripted_client) -> None:
    client, double = scripted_client({"FREQ?": "47500"}, check=False)
    client.set_frequency(47000)
    assert client.query("FREQ?") == "47500"
    assert double.commands == ["FREQ 47000.0", "FREQ?"]


def test_silent_drive_raises_drive_timeout(scripted_client) -> None:
    client, _ = scripted_client({"SILENT?": None}, timeout=0.2)
    with pytest.raises(DriveTimeout, match="SILENT"):
        client.query("SILENT?", check=False)


def test_query_without_reply_and_without_error_is_a_protocol_error(scripted_client) -> None:
    client, _ = scripted_client({"SILENT?": None})
    with pytest.raises(DriveProtocolError, match="no reply"):
        client.query("SILENT?")


def test_malformed_replies_are_protocol_errors(scripted_client) -> None:
    client, _ = scripted_client(
        {"MODE?": "SIDEWAYS", "FREQ?": "fast", "OUTP?": "maybe", "*IDN?": "only,three,fields"}
    )
    for call in (client.mode, client.frequency, client.output, client.idn):
        with pytest.raises(DriveProtocolError):
            call()


@pytest.mark.parametrize(
    "call",
    [
        lambda d: d.set_frequency(float("nan")),
        lambda d: d.set_voltage(float("inf")),
        lambda d: d.set_phase("ninety"),
        lambda d: d.set_ramp(True),
        lambda d: d.set_mode("SIDEWAYS"),
        lambda d: d.measure_current("BOTH"),
        lambda d: d.write("FREQ µ"),
        lambda d: d.write("FREQ 47000;FREQ?"),
    ],
)
def test_bad_arguments_are_refused_before_anything_is_sent(scripted_client, call) -> None:
    client, double = scripted_client()
    with pytest.raises(UsageError):
        call(client)
    assert double.commands == []


def test_exchange_tells_the_lines_own_error_query_from_the_sentinel(scripted_client) -> None:
    client, _ = scripted_client({"FREQ?": "47500"})
    result = client.exchange("FREQ?;BOGUS;SYST:ERR?")
    # BOGUS is a set command the double accepts; the line's own SYST:ERR? is a reply.
    assert result.replies == ["47500", '0,"No error"']
    assert result.errors == []
    result = client.exchange("FREQ?;NOPE?;SYST:ERR?")
    assert result.replies == ["47500", '-113,"Undefined header"']
    assert result.errors == []
    result = client.exchange("NOPE?;NOPE?")
    assert result.replies == []
    assert result.errors == [(-113, "Undefined header")] * 2


def test_stale_reply_from_an_earlier_session_is_discarded_on_open(drive_on_pty) -> None:
    path, _ = drive_on_pty({"FREQ?": "47500", "VOLT?": "300"})
    with serial.Serial(path, timeout=2) as earlier:
        earlier.write(b"VOLT?\n")
        assert earlier.readline() == b"300\n"
        earlier.write(b"VOLT?\n")  # reply left unread in the port's input queue
        while earlier.in_waiting < 4:
            pass
    with DriveClient(path) as client:
        assert client.frequency() == 47500.0


def test_missing_port_is_a_connection_error(tmp_path) -> None:
    with pytest.raises(DriveConnectionError, match="cannot open"):
        DriveClient(str(tmp_path / "no-such-port"))


def test_loop_url_carries_exactly_the_command_lines() -> None:
    with DriveClient("loop://", timeout=0.5, check=False) as client:
        client.set_frequency(41000.5)
        client.set_mode(Mode.STAT)
        expected = b"FREQ 41000.5\nMODE STAT\n"
        assert client.serial.read(len(expected)) == expected
        # loop:// echoes, so an unchecked query reads its own line back.
        assert client.query("MEAS:SPE?") == "MEAS:SPE?"


def test_loop_url_checked_set_reads_the_echoed_error_query_as_a_protocol_error() -> None:
    with (
        DriveClient("loop://", timeout=0.5) as client,
        pytest.raises(DriveProtocolError, match="error-queue reply"),
    ):
        client.set_power(True)


def test_client_over_an_open_port(drive_on_pty) -> None:
    path, double = drive_on_pty({"*OPC?": "1"})
    with serial.Serial(path, timeout=2) as link:
        client = DriveClient.over(link)
        assert client.opc() is True
    assert double.commands == ["*OPC?", "SYST:ERR?"]


def test_double_answers_like_a_drive() -> None:
    double = ScriptedDrive({"A?": "1"})
    assert double.feed(b"A?;B?\r\nSYST:ERR?\n") == b'1\n-113,"Undefined header"\n'


def test_a_reply_with_more_units_than_queries_is_refused_and_the_client_resyncs(
    tmp_path,
) -> None:
    # A departed host's stale half ("MEAS:SPE?;") joined to this client's first line
    # makes "MEAS:SPE?;FREQ?": its two units answer another line, not FREQ?.
    live = LiveDrive(tmp_path)
    try:
        live.send(b"MEAS:SPE?;")
        client = DriveClient.over(live.serial)
        with pytest.raises(DriveProtocolError, match="asked 1 query but was answered by 2 units"):
            client.query("FREQ?")
        assert client.in_step
        frequency = float(client.query("FREQ?"))
        assert abs(frequency - 47500.0) < 10.0  # the PWM counter's nearest, 47505.9 Hz
        assert client.query_floats("MEAS:SPE?;FREQ?") == [0.0, frequency]
        # the same for a step and its queries sent as one line with the sentinel
        live.send(b"MEAS:SPE?;")
        with pytest.raises(DriveProtocolError, match="and the error query but was answered by 3"):
            client.step_and_query(0.01, "FREQ?")
        assert float(client.step_and_query(0.01, "FREQ?")) == frequency
    finally:
        live.close()
