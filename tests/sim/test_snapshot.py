"""State snapshots answer the state queries exactly as the live firmware does."""

from __future__ import annotations

import dataclasses

import pytest

from usmdrive import params
from usmdrive.firmware_model.readout import READINGS
from usmdrive.protocol import Command, CommandId, Interpreter, Vibrator
from usmdrive.protocol.formatting import format_reply
from usmdrive.sim import Engine
from usmdrive.sim.snapshot import SNAPSHOT_QUERIES, take_snapshot

#: host lines that bring the drive into states worth comparing in
STATES = (
    "",
    "OUTP ON;:SYST:STEP 0.05",  # ramping
    "LOAD:TORQ 0.1;:FREQ 47200;:SYST:STEP 0.4",  # running, loaded
    "MODE DUAL;:PHAS 30;:VOLT 250;:SYST:STEP 0.2",  # both vibrators driven
    "MODE DIFF;:DIR REV;:SYST:STEP 0.3",
    "SYST:POW OFF;:SYST:STEP 0.01",  # no bridge supply
    "*RST",
)


def _queries() -> list[Command]:
    out = []
    for cid in sorted(SNAPSHOT_QUERIES, key=lambda c: c.value):
        out.append(Command(cid, True, ()))
        if cid in READINGS:
            out += [Command(cid, True, (Vibrator.STAT,)), Command(cid, True, (Vibrator.ROT,))]
    return out


@pytest.mark.parametrize("upto", range(1, len(STATES) + 1))
def test_snapshot_answers_every_state_query_as_the_firmware(upto: int) -> None:
    engine = Engine(params.load())
    host = Interpreter(engine.firmware)
    for line in STATES[:upto]:
        host.feed(line.encode() + b"\n")
    snapshot = take_snapshot(engine)
    for command in _queries():
        assert format_reply(snapshot.answer(command)) == format_reply(
            engine.firmware.execute(command)
        ), command


def test_snapshot_stays_as_taken_while_the_engine_runs_on() -> None:
    engine = Engine(params.load())
    host = Interpreter(engine.firmware)
    host.feed(b"OUTP ON;:SYST:STEP 0.2\n")
    snapshot = take_snapshot(engine)
    speed = snapshot.answer(Command(CommandId.MEAS_SPE, True, ()))
    host.feed(b"FREQ 46000;:SYST:STEP 0.2\n")
    assert snapshot.answer(Command(CommandId.SYST_TIME, True, ())) == pytest.approx(0.2)
    assert snapshot.answer(Command(CommandId.MEAS_SPE, True, ())) == speed
    assert engine.firmware.bench.speed_rpm != speed
    with pytest.raises(dataclasses.FrozenInstanceError):
        snapshot.ticks = 0  # type: ignore[misc]


def test_a_query_that_needs_history_is_not_answered_from_a_snapshot() -> None:
    assert CommandId.MEAS_SPE_RIPP not in SNAPSHOT_QUERIES
    assert CommandId.TST not in SNAPSHOT_QUERIES
    snapshot = take_snapshot(Engine(params.load()))
    with pytest.raises(ValueError):
        snapshot.answer(Command(CommandId.MEAS_SPE_RIPP, True, ()))
