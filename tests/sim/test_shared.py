"""The engine shared with its own thread: same replies, same order, queries not held up."""

from __future__ import annotations

import threading
import time

import pytest

from usmdrive import params
from usmdrive.protocol import Interpreter
from usmdrive.sim import ClockKind, Engine
from usmdrive.sim.engine_thread import EngineThread
from usmdrive.sim.shared import SharedEngine, SnapshotInstrument

#: a host session: sets, steps, status and error queries, bad input, a reset
SESSION = (
    "*IDN?;*OPC?",
    "FREQ 47200;FREQ?;:MEAS:FREQ?;:SYST:TIME?",
    "LOAD:TORQ 0.1;:OUTP ON;:SYST:STEP 0.3;:MEAS:SPE?;TORQ?;POW?;CURR?;CURR? ROT",
    "STAT:OPER:COND?;:STAT:OPER?;:STAT:QUES:COND?;*STB?;*ESR?",
    "VOLT 400;FOO?;:VOLT?;:SYST:ERR:COUN?;:SYST:ERR?",
    "MODE DUAL;*WAI;MODE?;:SYST:STEP 0.2;:MEAS:PHAS? ROT;VOLT?;CURR:AC?;TEMP? ROT",
    "DETACH",  # the stator's current sensor stops answering: device error 102
    "SYST:STEP 0.05;:MEAS:CURR? STAT;:SYST:ERR:ALL?;*ESR?",
    "MEAS:SPE:RIPP?;*TST?",
    "FREQ?*IDN?",
    "*RST;SYST:TIME?;OUTP?;:SYST:ERR?;*CLS;*STB?",
)


def _replies(interpreter: Interpreter, engine: Engine) -> list[bytes]:
    out = []
    for line in SESSION:
        if line == "DETACH":
            engine.i2c.detach(engine.params.power.sensor.stator_address)
            continue
        out.append(interpreter.feed(line.encode() + b"\n"))
    return out


def test_virtual_clock_session_replies_as_with_the_firmware_alone() -> None:
    direct = Engine(params.load())
    expected = _replies(Interpreter(direct.firmware), direct)
    shared_engine = Engine(params.load())
    shared = SharedEngine(shared_engine)
    got = _replies(Interpreter(SnapshotInstrument(shared)), shared_engine)
    assert got == expected
    assert b"102" in got[6]  # the device error reached the queue, in order


def test_errors_posted_by_the_server_come_before_the_firmwares() -> None:
    engine = Engine(params.load())
    shared = SharedEngine(engine)
    host = Interpreter(SnapshotInstrument(shared))
    engine.i2c.detach(engine.params.power.sensor.stator_address)
    host.feed(b"SYST:STEP 0.05\n")  # raises 102 inside the hold
    shared.post_error(100, "Internal firmware error")
    assert host.feed(b"SYST:ERR:ALL?\n") == (
        b'100,"Internal firmware error",102,"Current sensor not answering"\n'
    )


def _held_elsewhere(shared: SharedEngine) -> tuple[threading.Thread, threading.Event]:
    """A thread that holds ``shared`` until the returned event is set."""
    held, release = threading.Event(), threading.Event()

    def hold() -> None:
        with shared.holding(yielded_to=False):
            held.set()
            release.wait(30.0)

    thread = threading.Thread(target=hold, daemon=True)
    thread.start()
    assert held.wait(30.0)
    return thread, release


def test_a_state_query_is_answered_while_another_thread_holds_the_engine() -> None:
    shared = SharedEngine(Engine(params.load()))
    host = Interpreter(SnapshotInstrument(shared))
    host.feed(b"FREQ 50000\n")  # 100 MHz / 2000: produced exactly
    holder, release = _held_elsewhere(shared)
    try:
        assert host.feed(b"FREQ?;:MEAS:SPE?;:SYST:TIME?\n") == b"50000.0;0.0;0.0\n"
    finally:
        release.set()
        holder.join()


def test_a_set_waits_for_the_holder_and_the_query_after_it_sees_it() -> None:
    shared = SharedEngine(Engine(params.load()))
    host = Interpreter(SnapshotInstrument(shared))
    holder, release = _held_elsewhere(shared)
    replies: list[bytes] = []
    line = threading.Thread(target=lambda: replies.append(host.feed(b"VOLT 120;VOLT?\n")))
    line.start()
    line.join(0.2)
    assert line.is_alive() and not replies  # the set is waiting for the engine
    release.set()
    line.join(30.0)
    holder.join()
    assert replies == [b"120.0\n"]


def test_engine_thread_ticks_a_real_clock_engine_until_stopped() -> None:
    engine = Engine(params.load(), ClockKind.REAL)
    shared = SharedEngine(engine)
    ticked = threading.Event()

    def tick() -> float:
        delay = engine.run_due(0.0)
        if engine.ticks >= 3:
            ticked.set()
        return delay

    worker = EngineThread(shared, tick, on_failure=lambda exc: None)
    worker.start()
    try:
        assert ticked.wait(30.0)
        with shared.holding():
            assert shared.snapshot.ticks == engine.ticks >= 3
    finally:
        worker.stop()
    assert not worker.alive and worker.failure is None
    with pytest.raises(RuntimeError):
        worker.start()


def test_engine_thread_keeps_the_failure_that_ended_it() -> None:
    shared = SharedEngine(Engine(params.load()))
    told: list[BaseException] = []

    def tick() -> float:
        raise OSError("disk gone")

    worker = EngineThread(shared, tick, on_failure=told.append)
    worker.start()
    worker.stop()
    assert isinstance(worker.failure, OSError) and told == [worker.failure]


def test_sets_and_the_queries_after_them_keep_their_order_while_the_engine_ticks() -> None:
    engine = Engine(params.load(), ClockKind.REAL)
    shared = SharedEngine(engine)
    host = Interpreter(SnapshotInstrument(shared))
    host.feed(b"OUTP ON\n")
    worker = EngineThread(shared, lambda: engine.run_due(0.0), on_failure=lambda exc: None)
    worker.start()
    try:
        replies = []
        for v in range(100, 300):
            replies.append(host.feed(f"VOLT {v};VOLT?;:OUTP?;*OPC?\n".encode()))
            if v == 200:  # the rest while the engine is known to tick
                deadline = time.monotonic() + 30.0
                while engine.ticks == 0 and time.monotonic() < deadline:
                    time.sleep(0.001)
                assert engine.ticks > 0
    finally:
        worker.stop()
    assert replies == [f"{float(v)};1;1\n".encode() for v in range(100, 300)]
