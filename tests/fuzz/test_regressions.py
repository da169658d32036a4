"""Bugs the fuzzers found, one test each, with the smallest input that showed them.

The bugs outside the protocol layer (the engine and plant blowing up in DUAL, DIFF and
ROT at tiny amplitudes, a departed host's half line kept) were fixed after they were
found; the tests now guard the fixes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from tests.fuzz.live import LiveDrive
from usmdrive.protocol import Command, Interpreter, parse_line
from usmdrive.sim import Engine


@pytest.mark.parametrize(
    ("text", "on"),
    [
        ("OUTP 1E+999999999", True),
        ("OUTP -1e999999999", True),
        ("SYST:POW 1E-999999999", False),
    ],
)
def test_a_boolean_with_an_exponent_beyond_the_decimal_context(text: str, on: bool) -> None:
    # Found by atheris: abs() of Decimal('1E+999999999') raised decimal.Overflow out of
    # the parser, out of Interpreter.feed, and took the emulator down (one line, one
    # dead port). A number that does not round to 0 is ON (PROTOCOL.md 4.4).
    (command,) = parse_line(text)
    assert command == Command(command.id, False, (on,))


def test_the_atheris_crash_input_runs_through_the_interpreter(
    engine_interpreter: Callable[[], tuple[Engine, Interpreter]],
) -> None:
    _, interp = engine_interpreter()
    # The crash file's text (its first two bytes chose the target and the chunking).
    assert interp.feed(b"RA1018.0e 2.5;:outPut 1E+999999999\n\tHN\nOUTP?\n") == b"1\n"
    assert _codes(interp) == [-102, -113]  # "RA1018.0e": "." after a header; "HN"


def test_the_emulator_survives_a_boolean_beyond_the_decimal_context(tmp_path: Path) -> None:
    live = LiveDrive(tmp_path)
    try:
        live.send(b"OUTP 1E+999999999\n*IDN?;:OUTP?\n")
        identity, output = live.read_units(2)
        assert identity.startswith("usmdrive,") and output == "1"
        assert live.alive()
    finally:
        live.close()


def _codes(interp: Interpreter) -> list[int]:
    return [code for code, _ in interp.error_queue.pop_all()]


@pytest.mark.parametrize(
    "setup",
    [
        # *RST defaults (output off), MODE DUAL, SYST:STEP 1: speed 2.8e22 rpm, temperature
        # 1.7e30 degC, error 100, SYST:TIME? stops at 0.801 s; *RST keeps the temperature.
        "MODE DUAL",
        "MODE DIFF",
        # The live state machine's shrunk case: DIFF at 3 mVpp, output on: -16265 rpm and
        # error 100 at 0.021 s.
        "MODE DIFF;:VOLT 3 MV;:OUTP ON",
    ],
    ids=["dual-off", "diff-off", "diff-3mV"],
)
def test_an_idle_dual_drive_survives_a_long_step(
    engine_interpreter: Callable[[], tuple[Engine, Interpreter]], setup: str
) -> None:
    _, interp = engine_interpreter()
    interp.feed(f"{setup}\nSYST:STEP 1\n".encode())
    reply = interp.feed(b"MEAS:SPE?;TEMP?;:SYST:TIME?\n")
    assert reply.count(b"\n") == 1  # one response message
    speed, temp, elapsed = (float(x) for x in reply.split(b";"))
    # at 3 mVpp with the output on the rotor stands still at full amplitude: the stall
    # report (104) is the firmware's right answer, a model failure (100) is not
    stalled = "OUTP ON" in setup
    assert _codes(interp) == ([104] if stalled else [])
    assert abs(speed) < 1.0
    assert temp < 30.0
    assert math.isclose(elapsed, 1.0)


@pytest.mark.parametrize(
    ("lines", "top_rpm"),
    [
        # MODE DUAL after 1.5 s of STAT: 5497 rpm, then OverflowError in exp_foh (error 100)
        (b"OUTP ON;:SYST:STEP 1\nSYST:STEP 0.5\nMODE DUAL;:SYST:STEP 1\n", 60.0),
        # MODE ROT against a 2 N*m brake: 2305 rpm, 2.7e7 degC, SYST:TIME? stops at 0.742 s
        (
            b"OUTP ON\nSYST:STEP 0.3679\nSYST:STEP 0.274\n"
            b"PHAS 2.5E+0rad;:LOAD:TORQ 2;:MODE ROT\nSYST:STEP 0.3\n",
            25.0,
        ),
    ],
    ids=["to-dual", "to-rot-braked"],
)
def test_switching_a_running_drive_keeps_the_speed_bounded(
    engine_interpreter: Callable[[], tuple[Engine, Interpreter]], lines: bytes, top_rpm: float
) -> None:
    _, interp = engine_interpreter()
    interp.feed(lines)
    speed = float(interp.feed(b"MEAS:SPE?\n"))
    assert _codes(interp) == []
    assert 0.0 <= speed < top_rpm  # the no-load speeds: 37.5 rpm dual, 12.3 rpm rotor


def test_a_rotor_drive_with_the_supply_off_stays_at_rest(
    engine_interpreter: Callable[[], tuple[Engine, Interpreter]],
) -> None:
    # Found by the deep profile of test_framing.py: 6054 rpm and an OverflowError in
    # exp_foh (error 100) at 0.051 s; without the first 50 ms at rest it does not happen.
    _, interp = engine_interpreter()
    interp.feed(b"SYST:STEP 0.05\nMODE ROT\nSYST:POW 0\nOUTP ON;:SYST:STEP 0.01\n")
    speed = float(interp.feed(b"MEAS:SPE?\n"))
    assert _codes(interp) == []
    assert speed == 0.0


def test_a_partial_line_is_discarded_when_the_host_closes_the_port(tmp_path: Path) -> None:
    live = LiveDrive(tmp_path)
    try:
        live.send(b"FREQ 5")
        time.sleep(0.2)  # the bytes reach the emulator before the port closes
        # A host that opens the port within the emulator's reaction time to the hang-up
        # is taken for the same host (PROTOCOL.md 1); 0.2 s after the last close the
        # emulator has seen the hang-up even on a loaded machine (waiting after opening
        # does not help: docs/robustness.md, "The limit").
        live.reconnect(gap_s=0.2)
        live.send(b"0000\nFREQ?;:SYST:ERR?\n")
        frequency, error = live.read_units(2)
        # "0000" alone is a syntax error; "FREQ 50000" must not have run.
        assert error.startswith("-102,") or error.startswith("-113,"), error
        assert float(frequency) != 50000.0
    finally:
        live.close()


def test_a_host_that_reopens_at_once_and_sends_del_first_never_runs_a_stale_half(
    tmp_path: Path,
) -> None:
    # PROTOCOL.md 1: whether or not the emulator saw the hang-up before the reopen, a
    # lone DEL and LF first make the joined line (or DEL alone) one discarded line.
    live = LiveDrive(tmp_path)
    try:
        for _ in range(5):
            live.send(b"FREQ 5")
            time.sleep(0.05)  # the bytes reach the emulator before the port closes
            live.reconnect()
            live.send(b"\x7f\n0000\nFREQ?;:SYST:ERR?;:SYST:ERR?;:SYST:ERR?\n")
            frequency, *errors = live.read_units(4)
            codes = [e.split(",")[0] for e in errors]
            assert codes[0] == "-101" and codes[1] in ("-102", "-113"), errors
            assert codes[2] == "0", errors
            assert float(frequency) != 50000.0
    finally:
        live.close()


def test_a_mode_switch_never_turns_the_rotor_against_the_direction(
    engine_interpreter: Callable[[], tuple[Engine, Interpreter]],
) -> None:
    # Found by the state machine: the rotor, run in STAT FWD, then switched to ROT FWD
    # with a 10 s ramp at 47.2 kHz, turns at -0.17 ... -0.56 rpm while the amplitude is
    # 4-8 % (no brake set); the steady plant gives 0 rpm there, and single-period ramp
    # ticks give a different (positive) trace.
    _, interp = engine_interpreter()
    interp.feed(
        b"OUTP ON\nSYST:STEP 0.3679\nMODE ROT\nSYST:STEP 0.104\nOUTP:RAMP 10\nFREQ 47196.4\n"
    )
    speeds = [float(interp.feed(b"SYST:STEP 0.05;:MEAS:SPE?\n")) for _ in range(8)]
    assert min(speeds) >= -0.05, speeds
