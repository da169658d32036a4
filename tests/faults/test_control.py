"""The control port's command set, in process: parsing, replies, errors that change nothing."""

from __future__ import annotations

import pytest

from usmdrive import params
from usmdrive.faults import (
    BridgeShort,
    Group,
    GroupOpen,
    I2cStuck,
    LineDelay,
    LineDrop,
    LineFlip,
    ResonanceJump,
    RotorJam,
    SensorFrozen,
    SensorNack,
    SupplySag,
)
from usmdrive.faults.control import IDENTITY, ControlInterpreter
from usmdrive.protocol import Vibrator
from usmdrive.sim import ClockKind, Engine, Fidelity

P = params.load()


@pytest.fixture
def port() -> tuple[Engine, ControlInterpreter, list[str]]:
    engine = Engine(P)
    log: list[str] = []
    return engine, ControlInterpreter(engine.faults, engine.time, on_change=log.append), log


def _q(control: ControlInterpreter, line: str) -> str:
    return control.feed(line.encode() + b"\n").decode()


def _errors(control: ControlInterpreter) -> list[int]:
    codes = []
    while True:
        code = int(_q(control, "SYST:ERR?").split(",")[0])
        if code == 0:
            return codes
        codes.append(code)


@pytest.mark.parametrize(
    ("line", "fault"),
    [
        ("FAULT:INJ SENS:NACK,STAT", SensorNack(Vibrator.STAT)),
        ("fault:inject sensor:nack, rotor", SensorNack(Vibrator.ROT)),
        ("FAULT:INJ SENSOR:FROZEN,ROT", SensorFrozen(Vibrator.ROT)),
        ("FAULT:INJ I2C:STUCK", I2cStuck()),
        ("FAULT:INJ BRID:SHOR,AP", BridgeShort(Group.AP)),
        ("FAULT:INJ BRIDGE:SHORT,a", BridgeShort(Group.A)),
        ("FAULT:INJ PIEZ:OPEN,BP", GroupOpen(Group.BP)),
        ("FAULT:INJ SUPP:SAG,9.5", SupplySag(9.5)),
        ("FAULT:INJ SUPPLY:SAG,9500 MV", SupplySag(9.5)),
        ("FAULT:INJ ROT:JAM", RotorJam()),
        ("FAULT:INJ RES:JUMP,-250", ResonanceJump(-250.0)),
        ("FAULT:INJ RES:JUMP,0.2KHZ,STAT", ResonanceJump(200.0, Vibrator.STAT)),
        ("FAULT:INJ RESONANCE:JUMP,100,BOTH", ResonanceJump(100.0)),
        ("FAULT:INJ LINE:DROP,0.01", LineDrop(0.01)),
        ("FAULT:INJ LINE:FLIP,1e-3", LineFlip(0.001)),
        ("FAULT:INJ LINE:DEL,50 MS", LineDelay(0.05)),
        ("FAULT:INJ LINE:DEL,MAX", LineDelay(10.0)),
        ("FAULT:INJ SUPP:SAG,MIN", SupplySag(0.0)),
        ("FAULT:INJ RES:JUMP,0.01 MHZ", ResonanceJump(10000.0)),
        ("FAULT:INJ LINE:DROP,1e-999999999", LineDrop(0.0)),
        ("FAULT:INJ SUPP:SAG,+9.5E0 v", SupplySag(9.5)),
        (":FAULT:INJ SENS:NACK,STAT", SensorNack(Vibrator.STAT)),
    ],
)
def test_every_fault_is_injected_by_name(port, line: str, fault) -> None:
    engine, control, log = port
    assert _q(control, line) == ""
    assert engine.faults.active() == (fault,)
    assert _errors(control) == []
    assert log == [f"inject {fault.describe()}"]


def test_list_count_clear(port) -> None:
    engine, control, _ = port
    assert _q(control, "FAULT:LIST?") == "NONE\n"
    control.feed(b"FAULT:INJ SENS:NACK,STAT;FAULT:INJ SUPP:SAG,10;FAULT:INJ SENS:NACK,ROT\n")
    assert _q(control, "FAULT:LIST?") == '"SENS:NACK,STAT","SUPP:SAG,10.0","SENS:NACK,ROT"\n'
    assert _q(control, "FAULT:COUN?") == "3\n"
    control.feed(b"FAULT:CLE SENS:NACK,ROT\n")
    assert engine.faults.active() == (SensorNack(Vibrator.STAT), SupplySag(10.0))
    control.feed(b"FAULT:CLEAR sens:nack\n")
    assert engine.faults.active() == (SupplySag(10.0),)
    control.feed(b"FAULT:CLE SENS:NACK\n")  # nothing of that kind: nothing to do
    assert _errors(control) == []
    control.feed(b"FAULT:CLE ALL\n")
    assert engine.faults.active() == ()
    assert _q(control, "FAULT:COUNT?") == "0\n"


def test_identity_time_and_replies_in_order(port) -> None:
    engine, control, _ = port
    engine.step(0.25)
    # one response message per line, units in the order of the queries
    assert _q(control, "*IDN?;SYST:TIME?") == f"{IDENTITY};0.25\n"
    assert _q(control, "FAULT:COUN?;FOO?;*OPC?") == "0;1\n"  # the error adds no unit
    assert _q(control, "SYST:ERR?") == '-113,"Undefined header"\n'
    assert _q(control, "*CLS") == ""
    assert _q(control, "SYSTEM:ERROR:NEXT?") == '0,"No error"\n'


@pytest.mark.parametrize(
    ("line", "code"),
    [
        ("FAULT:INJ FOO:BAR", -224),  # no such fault
        ("FAULT:INJ SENS:NACK,MIDDLE", -224),  # no such vibrator
        ("FAULT:INJ BRID:SHOR,C", -224),  # no such group
        ("FAULT:INJ SENS:NACK", -109),  # needs its vibrator
        ("FAULT:INJ", -109),
        ("FAULT:INJ ROT:JAM,1", -108),  # takes nothing
        ("FAULT:INJ SENS:NACK,STAT,ROT", -108),
        ("FAULT:INJ SUPP:SAG,200", -222),  # beyond the range
        ("FAULT:INJ SUPP:SAG,-1", -222),
        ("FAULT:INJ LINE:DROP,1.5", -222),
        ("FAULT:INJ LINE:DEL,0", -222),
        ("FAULT:INJ RES:JUMP,20 KHZ", -222),
        ("FAULT:INJ SUPP:SAG,9 HZ", -104),  # wrong unit
        ("FAULT:INJ SUPP:SAG,STAT", -224),  # a keyword for a number, as VOLT STAT on the host
        ("FAULT:INJ SUPP:SAG,'9'", -104),  # a string for a number
        ("FAULT:INJ SUPP:SAG,9.5.3", -102),  # no number, as VOLT 9.5.3 on the host
        ("FAULT:INJ LINE:DEL,DEF", -224),  # no default (MIN and MAX are the range's ends)
        # numbers beyond a decimal context: saturated and out of range, as on the host port
        ("FAULT:INJ SUPP:SAG,1E+999999999", -222),
        ("FAULT:INJ RES:JUMP,1e999999999", -222),
        ("FAULT:INJ LINE:DROP,-1e999999999", -222),
        ("FAULT:INJ RES:JUMP,1e999999 KHZ", -222),
        ("FAULT:INJ RES:JUMP,-1e999999 KHZ", -222),
        ("FAULT:INJ LINE:DEL,1e999999999999999999 MS", -222),
        ("FAULT:INJ LINE:DEL,1e-999999999 US", -222),  # 0 s: the range is open at 0
        ("FAULT:INJ SUPP:SAG,1e99999999999999999999999", -222),
        ("FAULT:INJ SENS:NACK,3", -104),  # a number for a keyword
        ("FAULT:INJ 'SENS:NACK'", -104),
        ("FAULT:INJ SENS:NACK,,STAT", -102),
        ("FAULT:INJ? SENS:NACK,STAT", -100),  # set only
        ("FAULT:LIST", -100),  # query only
        ("FAULT:LIST? ALL", -108),
        ("FAULT:CLE ALL,SENS:NACK", -108),
        ("FAULT:CLE SUPP:SAG,STAT", -108),  # no target
        ("FAULT:CLE", -109),
        ("FAULT:FOO ROT:JAM", -113),
        ("FREQ 47000", -113),  # the host's commands are not here
        ("*RST", -113),
        ("FAULT:INJ(ROT:JAM)", -102),
        ("FAULT:INJ ROT:JAM\x01", -101),
        ("X" * 300, -363),
    ],
)
def test_bad_commands_get_scpi_errors_and_change_nothing(port, line: str, code: int) -> None:
    engine, control, log = port
    engine.faults.inject(SupplySag(10.0))
    assert control.feed(line.encode("latin-1") + b"\n") == b""
    assert _errors(control) == [code]
    assert engine.faults.active() == (SupplySag(10.0),)
    assert log == []


def test_negative_zero_and_subnormal_numbers_are_plain_zero(port) -> None:
    _, control, _ = port
    control.feed(b"FAULT:INJ SUPP:SAG,-0;FAULT:INJ RES:JUMP,1e-320\n")
    assert _errors(control) == []
    assert _q(control, "FAULT:LIST?") == '"SUPP:SAG,0.0","RES:JUMP,0.0"\n'


def test_an_error_in_one_command_leaves_the_others_of_the_line(port) -> None:
    engine, control, _ = port
    assert _q(control, "FAULT:INJ FOO;FAULT:INJ ROT:JAM;FAULT:COUN?") == "1\n"
    assert engine.faults.active() == (RotorJam(),)
    assert _errors(control) == [-224]


def test_cls_clears_this_ports_queue(port) -> None:
    _, control, _ = port
    control.feed(b"FOO\nBAR\n*CLS\n")
    assert _errors(control) == []


def test_a_fault_the_fidelity_does_not_model_is_a_settings_conflict() -> None:
    engine = Engine(P, fidelity=Fidelity.SWITCH)
    control = ControlInterpreter(engine.faults, engine.time)
    control.feed(b"FAULT:INJ PIEZ:OPEN,A\n")
    assert _errors(control) == [-221]
    assert engine.faults.active() == ()


def test_line_delay_is_accepted_on_the_real_clock_too() -> None:
    engine = Engine(P, ClockKind.REAL)
    control = ControlInterpreter(engine.faults, engine.time)
    control.feed(b"FAULT:INJ LINE:DEL,0.1\n")
    assert _errors(control) == []
    assert engine.faults.active() == (LineDelay(0.1),)


def test_bytes_in_any_chunks(port) -> None:
    engine, control, _ = port
    out = b"".join(control.feed(bytes([b])) for b in b"FAULT:INJ ROT:JAM\r\nFAULT:COUN?\n")
    assert out == b"1\n"
    assert engine.faults.active() == (RotorJam(),)


def test_error_queue_overflows_like_the_hosts(port) -> None:
    _, control, _ = port
    control.feed(b"FOO\n" * 20)
    codes = _errors(control)
    assert len(codes) == 16
    assert codes[-1] == -350


def test_a_jump_of_both_resonances_clears_with_both(port) -> None:
    engine, control, _ = port
    control.feed(b"FAULT:INJ RES:JUMP,100,BOTH\n")
    assert len(engine.faults.active()) == 1
    control.feed(b"FAULT:CLE RES:JUMP,BOTH\n")
    assert _errors(control) == []
    assert engine.faults.active() == ()
