"""SCPI-99 status registers, *TST?, SYST:CLOC?, SYST:ECHO? and SYST:TIME? through the wire.

The registers' logic against a device double that sets the conditions; the firmware's
real conditions, self-test and time against the engine behind the interpreter.
"""

from __future__ import annotations

import pytest
from protocol_fakes import FakeInstrument

from usmdrive import params
from usmdrive.faults.kinds import RotorJam, SensorNack, SupplySag
from usmdrive.protocol import Interpreter, Vibrator
from usmdrive.protocol.status import ConditionRegister, OperationBit, QuestionableBit
from usmdrive.sim import ClockKind, Engine
from usmdrive.sim.scenario import from_mapping


class ConditionedInstrument(FakeInstrument):
    """A device double that owns SCPI registers whose conditions the test sets."""

    def __init__(self) -> None:
        super().__init__()
        self.operation = ConditionRegister()
        self.questionable = ConditionRegister()

    def condition_registers(self) -> tuple[ConditionRegister, ConditionRegister]:
        return self.operation, self.questionable


@pytest.fixture
def device() -> ConditionedInstrument:
    return ConditionedInstrument()


@pytest.fixture
def wire(device: ConditionedInstrument) -> Interpreter:
    return Interpreter(device)


def test_event_latches_a_rising_edge_once_even_if_the_condition_went_away(
    wire: Interpreter, device: ConditionedInstrument
) -> None:
    device.operation.update(0x102)
    device.operation.update(0x100)  # SETTling came and went between two reads
    assert wire.feed(b"STAT:OPER:COND?;EVEN?;EVEN?\n") == b"256;258;0\n"
    device.operation.update(0x100)  # no new edge: nothing latched
    assert wire.feed(b"STAT:OPER?\n") == b"0\n"
    device.operation.update(0)
    assert wire.feed(b"STAT:OPER?\n") == b"0\n"  # a falling edge is filtered out
    device.operation.update(0x100)
    assert wire.feed(b"STATUS:OPERATION:EVENT?\n") == b"256\n"


def test_summaries_go_to_stb_bits_3_and_7_through_the_enable_masks(
    wire: Interpreter, device: ConditionedInstrument
) -> None:
    device.questionable.update(int(QuestionableBit.TEMPERATURE))
    device.operation.update(int(OperationBit.TRACKING_READY))
    assert wire.feed(b"*STB?\n") == b"0\n"  # enables are 0 at power on
    wire.feed(b"STAT:QUES:ENAB 16;:STAT:OPER:ENAB 512\n")
    assert wire.feed(b"*STB?;STAT:QUES:ENAB?;:STAT:OPER:ENAB?\n") == b"136;16;512\n"
    wire.feed(b"*SRE 128\n")
    assert wire.feed(b"*STB?\n") == b"200\n"  # OPER | MSS | QUES
    assert wire.feed(b"STAT:OPER?;*STB?\n") == b"512;24\n"  # read: OPER gone (MAV set)
    wire.feed(b"*CLS\n")  # clears the events, keeps the masks
    assert wire.feed(b"*STB?;STAT:QUES?;:STAT:QUES:ENAB?\n") == b"0;0;16\n"


def test_preset_clears_the_enables_and_keeps_the_events(
    wire: Interpreter, device: ConditionedInstrument
) -> None:
    wire.feed(b"STAT:QUES:ENAB 1024;:STAT:OPER:ENAB 2\n")
    device.questionable.update(int(QuestionableBit.PULLED_OUT))
    wire.feed(b"STAT:PRES\n")
    # *STB? 16: MAV only, the summaries are gone with the enables
    assert wire.feed(b"STAT:QUES:ENAB?;:STAT:OPER:ENAB?;*STB?;:STAT:QUES?\n") == b"0;0;16;1024\n"


def test_enable_masks_are_15_bits_and_range_checked(wire: Interpreter) -> None:
    wire.feed(b"STAT:OPER:ENAB 32768\nSTAT:OPER:ENAB #H7FFF\n")
    assert wire.feed(b"STAT:OPER:ENAB?;:SYST:ERR?\n") == b'32767;-222,"Data out of range"\n'


def test_an_instrument_without_registers_reports_zeros(interp: Interpreter) -> None:
    assert interp.feed(b"STAT:OPER?;OPER:COND?;:STAT:QUES?;QUES:COND?\n") == b"0;0;0;0\n"


def test_echo_replies_its_marker_in_order(interp: Interpreter) -> None:
    assert interp.feed(b"SYST:ECHO? 2147483647;ECHO? 0;ECHO?;*OPC?\n") == b"2147483647;0;0;1\n"
    assert interp.feed(b"SYST:ECHO? -1;:SYST:ERR?\n") == b'-222,"Data out of range"\n'


# ------------------------------------------------------- the firmware's conditions


@pytest.fixture
def engine_wire() -> tuple[Engine, Interpreter]:
    engine = Engine(params.load(), ClockKind.VIRTUAL)
    return engine, Interpreter(engine.firmware)


def test_clock_kind_and_time_as_whole_periods(engine_wire) -> None:
    engine, wire = engine_wire
    assert wire.feed(b"SYST:CLOC?\n") == b"VIRT\n"
    # 9 and 60001 periods of 1 ms: the float products are 0.009000000000000001 and
    # 60.001000000000005 (the reported case; 60 s of stepping is too slow for here)
    assert 9 * 0.001 != 0.009 and 60001 * 0.001 != 60.001
    assert wire.feed(b"SYST:STEP 0.009;TIME?\n") == b"0.009\n"
    assert wire.feed(b"SYST:STEP 0.004;TIME?\n") == b"0.013\n"
    assert engine.ticks == 13
    engine.ticks = 60001  # the count a minute and a millisecond of stepping leaves
    assert wire.feed(b"SYST:TIME?\n") == b"60.001\n"
    assert (
        Interpreter(Engine(params.load(), ClockKind.REAL).firmware).feed(b"SYST:CLOC?\n")
        == b"REAL\n"
    )


def test_soft_start_ramps_settles_then_is_ready_for_tracking(engine_wire) -> None:
    _, wire = engine_wire
    assert wire.feed(b"STAT:OPER:COND?;:STAT:QUES:COND?;*TST?\n") == b"0;0;0\n"
    wire.feed(b"OUTP ON;:SYST:STEP 0.05\n")
    assert wire.feed(b"STAT:OPER:COND?\n") == b"256\n"  # ramping
    wire.feed(b"SYST:STEP 0.06\n")
    assert wire.feed(b"STAT:OPER:COND?\n") == b"2\n"  # full amplitude, settling
    wire.feed(b"SYST:STEP 0.2\n")
    assert wire.feed(b"STAT:OPER:COND?;EVEN?;:STAT:QUES:COND?\n") == b"512;770;0\n"
    wire.feed(b"OUTP OFF;:SYST:STEP 0.01\n")
    assert wire.feed(b"STAT:OPER:COND?\n") == b"256\n"  # the soft stop ramps


def test_faults_set_questionable_bits_and_fail_the_self_test(engine_wire) -> None:
    engine, wire = engine_wire
    wire.feed(b"OUTP ON;:SYST:STEP 0.3\n")
    engine.faults.inject(SupplySag(5.0))
    wire.feed(b"SYST:STEP 0.02\n")
    assert wire.feed(b"STAT:QUES:COND?;*TST?;:STAT:OPER:COND?\n") == b"8;4;0\n"
    engine.faults.clear_all()
    engine.faults.inject(SensorNack(Vibrator.ROT))
    wire.feed(b"SYST:STEP 0.02\n")
    assert wire.feed(b"STAT:QUES:COND?;*TST?\n") == b"512;2\n"
    engine.faults.clear_all()
    wire.feed(b"SYST:STEP 0.02\n")
    assert wire.feed(b"STAT:QUES:COND?;*TST?;:STAT:QUES?\n") == b"0;0;520\n"


def test_supply_off_is_no_bus_sag_and_not_judged_by_the_self_test(engine_wire) -> None:
    _, wire = engine_wire
    wire.feed(b"SYST:POW OFF;STEP 0.05\n")
    assert wire.feed(b"STAT:QUES:COND?;*TST?\n") == b"0;0\n"


def test_a_jammed_rotor_is_pulled_out_until_the_output_goes_off(engine_wire) -> None:
    engine, wire = engine_wire
    wire.feed(b"OUTP ON;:SYST:STEP 0.3\n")
    engine.faults.inject(RotorJam())
    wire.feed(b"SYST:STEP 0.3\n")
    assert wire.feed(b"STAT:QUES:COND?\n") == b"0\n"  # standing still, not yet 0.5 s
    wire.feed(b"SYST:STEP 0.3\n")
    assert wire.feed(b"STAT:QUES:COND?;:STAT:OPER:COND?\n") == b"1024;0\n"
    wire.feed(b"OUTP OFF;:SYST:STEP 0.2\n")
    assert wire.feed(b"STAT:QUES:COND?;EVEN?\n") == b"0;1024\n"


def test_a_hot_vibrator_is_questionable_temperature() -> None:
    hot = from_mapping({"start": {"initial_temp_c": 85.0}})
    wire = Interpreter(Engine(params.load(), ClockKind.VIRTUAL, scenario=hot).firmware)
    wire.feed(b"SYST:STEP 0.01\n")
    temp, questionable = wire.feed(b"MEAS:TEMP?;:STAT:QUES:COND?\n").split(b";")
    assert float(temp) > 80.0 and questionable == b"16\n"
