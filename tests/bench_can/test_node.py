"""CanBench on python-can's in-process virtual bus: broadcasts in simulated time, brake set
point from the bus, bad frames ignored and counted."""

from __future__ import annotations

from collections import Counter

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose

from usmdrive import params
from usmdrive.bench.can import (
    BRAKE_CMD,
    SPEED,
    STATUS,
    TEMPS,
    TORQUE,
    CanBench,
    decode,
    encode,
)
from usmdrive.protocol import Command, CommandId
from usmdrive.sim import Engine
from usmdrive.sim.scenario import Profile, Scenario
from usmdrive.sim.ticks import MACRO_PERIODS

from .conftest import drain, output_on


def _by_name(database, frames: list[can.Message]) -> dict[str, list[tuple[float, dict]]]:
    out: dict[str, list[tuple[float, dict]]] = {}
    for frame in frames:
        name, values = decode(database, frame)
        out.setdefault(name, []).append((frame.timestamp, values))
    return out


def _brake_frame(database, value_nm: float) -> can.Message:
    message = database.get_message_by_name(BRAKE_CMD)
    return can.Message(arbitration_id=message.frame_id, is_extended_id=False,
                       data=message.encode({"BrakeSetpoint": value_nm}, strict=False))


def test_one_simulated_second_carries_each_message_at_its_cycle_time(
        engine, bench_bus, database) -> None:
    bench, host = bench_bus
    output_on(engine)
    engine.step(1.0)
    frames = drain(host)
    counts = Counter(decode(database, f)[0] for f in frames)
    assert counts == {SPEED: 100, TORQUE: 100, TEMPS: 10, STATUS: 10}
    by_name = _by_name(database, frames)
    # stamped with simulated time: the due instants k * period
    assert_allclose([t for t, _ in by_name[SPEED]], 0.01 * np.arange(1, 101), atol=1e-9)
    assert_allclose([t for t, _ in by_name[TEMPS]], 0.1 * np.arange(1, 11), atol=1e-9)
    stamps = [f.timestamp for f in frames]
    assert stamps == sorted(stamps)
    assert bench.counters.frames_sent == 220


def test_broadcast_values_are_the_bench_readings(engine, bench_bus, database) -> None:
    _bench, host = bench_bus
    output_on(engine)
    engine.firmware.execute(Command(CommandId.LOAD_TORQ, False, (0.2,)))
    engine.step(0.5)
    last = {name: rows[-1][1] for name, rows in _by_name(database, drain(host)).items()}
    speed, torque, power, *_ = engine.measurements()
    assert speed > 10.0  # the motor runs
    assert_allclose(last[SPEED]["Speed"], speed, atol=0.005)
    assert_allclose(last[TORQUE]["Torque"], torque, atol=5e-5)
    assert_allclose(last[TORQUE]["Brake"], 0.2, atol=5e-5)
    assert_allclose(last[TORQUE]["Power"], power, atol=5e-4)
    assert_allclose(last[TEMPS]["StatorTemp"], engine.thermal.temps[0], atol=0.005)
    assert_allclose(last[TEMPS]["RotorTemp"], engine.thermal.temps[1], atol=0.005)
    assert_allclose(last[TEMPS]["AmbientTemp"], 25.0, atol=0.005)
    assert last[STATUS]["OutputOn"] == 1.0 and last[STATUS]["SupplyOn"] == 1.0
    assert last[STATUS]["Tripped"] == 0.0
    assert last[STATUS]["AliveCounter"] == 4.0  # fifth status frame, counted from 0


def test_ambient_follows_the_scenario(channel, database) -> None:
    scenario = Scenario(ambient=Profile((0.0, 1.0), (25.0, 35.0)))
    engine = Engine(params.load(), scenario=scenario)
    host = can.Bus(interface="virtual", channel=channel)
    bench = CanBench(engine, can.Bus(interface="virtual", channel=channel,
                                     preserve_timestamps=True))
    try:
        engine.step(0.5)
        temps = _by_name(database, drain(host))[TEMPS]
        # Each instance carries the reading at the end of the tick its due time falls in
        # (in a quiet stretch of virtual time a tick spans up to MACRO_PERIODS periods).
        late_s = MACRO_PERIODS * engine.dt
        for stamp, values in temps:
            ambient = values["AmbientTemp"]
            assert scenario.ambient(stamp) - 0.005 <= ambient
            assert ambient <= scenario.ambient(stamp + late_s) + 0.005
        assert len(temps) == 5
        assert_allclose(temps[-1][1]["AmbientTemp"], 30.0, atol=0.005)  # the step ends at 0.5
    finally:
        bench.close()
        host.shutdown()


def test_brake_set_point_from_the_bus_slows_the_motor(engine, bench_bus, database) -> None:
    bench, host = bench_bus
    output_on(engine)
    engine.step(1.0)
    free_rpm = _by_name(database, drain(host))[SPEED][-1][1]["Speed"]
    host.send(encode(database, BRAKE_CMD, {"BrakeSetpoint": 0.3}))
    engine.step(0.001)  # the first tick takes the frame
    assert engine.firmware.settings.load_torque_nm == pytest.approx(0.3)
    assert engine.bench.brake_nm == pytest.approx(0.3)
    engine.step(1.0)
    frames = _by_name(database, drain(host))
    braked_rpm = frames[SPEED][-1][1]["Speed"]
    assert free_rpm > 25.0
    assert braked_rpm < free_rpm - 5.0
    assert_allclose(frames[TORQUE][-1][1]["Brake"], 0.3, atol=5e-5)
    assert frames[STATUS][-1][1]["BrakeAccepted"] == 1.0
    assert bench.counters.brake_accepted == 1


def test_the_brake_adds_to_the_scenario_disturbance(channel, database) -> None:
    engine = Engine(params.load(), scenario=Scenario(load=Profile((0.0,), (0.1,))))
    host = can.Bus(interface="virtual", channel=channel)
    bench = CanBench(engine, can.Bus(interface="virtual", channel=channel,
                                     preserve_timestamps=True))
    try:
        assert bench.set_brake(0.25)
        assert engine.bench.brake_nm == pytest.approx(0.35)
        engine.step(0.01)
        assert engine.bench.brake_nm == pytest.approx(0.35)
        assert_allclose(_by_name(database, drain(host))[TORQUE][-1][1]["Brake"], 0.35,
                        atol=5e-5)
    finally:
        bench.close()
        host.shutdown()


def _twin() -> Engine:
    engine = Engine(params.load())
    output_on(engine)
    return engine


def test_bad_frames_are_ignored_and_counted(bench_bus, engine, database) -> None:
    bench, host = bench_bus
    output_on(engine)
    reference = _twin()
    bad = [
        _brake_frame(database, 5.0),  # over the range
        _brake_frame(database, -0.5),  # under it
        can.Message(arbitration_id=0x100, data=b"\x01", is_extended_id=False),  # short
        can.Message(arbitration_id=0x100, is_remote_frame=True, dlc=2, is_extended_id=False),
        can.Message(arbitration_id=0x100, data=b"\x2c\x01", is_extended_id=True),  # 29-bit
        can.Message(arbitration_id=0x7FF, data=b"\x2c\x01", is_extended_id=False),  # not ours
    ]
    for frame in bad:
        host.send(frame)
    engine.step(0.3)
    reference.step(0.3)
    c = bench.counters
    assert (c.brake_accepted, c.brake_rejected, c.frames_malformed, c.frames_foreign) == \
        (0, 2, 3, 1)
    assert c.last_brake_rejected
    assert engine.firmware.settings.load_torque_nm == 0.0
    assert engine.measurements()[0] == reference.measurements()[0]  # nothing changed
    status = _by_name(database, drain(host))[STATUS][-1][1]
    assert (status["BrakeRejected"], status["FramesMalformed"], status["LastBrakeRejected"]) \
        == (2.0, 3.0, 1.0)
    host.send(_brake_frame(database, 2.0))  # the range's end is in range
    engine.step(0.1)
    status = _by_name(database, drain(host))[STATUS][-1][1]
    assert (status["BrakeAccepted"], status["LastBrakeRejected"]) == (1.0, 0.0)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 0x7FF), st.booleans(), st.booleans(),
                          st.binary(max_size=8)), max_size=12))
def test_no_frame_makes_the_bench_raise(frames) -> None:
    engine = Engine(params.load())
    bench = CanBench(engine, can.Bus(interface="virtual", channel="fuzz-sink"), attach=False)
    try:
        for ident, extended, remote, data in frames:
            bench.handle(can.Message(arbitration_id=ident, is_extended_id=extended,
                                     is_remote_frame=remote, data=b"" if remote else data,
                                     dlc=len(data)))
        c = bench.counters
        assert c.brake_accepted + c.brake_rejected + c.frames_malformed + c.frames_foreign \
            == len(frames)
        low, high = 0.0, 2.0
        assert low <= engine.firmware.settings.load_torque_nm <= high
    finally:
        bench.close()


def test_reset_restarts_the_broadcasts_and_clears_the_set_point(
        engine, bench_bus, database) -> None:
    bench, host = bench_bus
    bench.set_brake(0.4)
    engine.step(0.5)
    drain(host)
    engine.firmware.execute(Command(CommandId.RST, False))
    assert engine.time_s == 0.0
    engine.step(0.05)
    speed = _by_name(database, drain(host))[SPEED]
    assert_allclose([t for t, _ in speed], [0.01, 0.02, 0.03, 0.04, 0.05], atol=1e-9)
    assert engine.firmware.settings.load_torque_nm == 0.0
    assert bench.counters.brake_accepted == 1  # the bench's own counters survive *RST


class _RefusingBus(can.BusABC):
    """A bus whose transmit buffer is always full."""

    def __init__(self) -> None:
        super().__init__(channel="refusing")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("transmit buffer full")

    def _recv_internal(self, timeout):
        return None, False


def test_a_bus_that_refuses_frames_is_counted_not_fatal(engine) -> None:
    bench = CanBench(engine, _RefusingBus())
    try:
        engine.step(0.1)
        assert bench.counters.send_errors == 22
        assert bench.counters.frames_sent == 0
        assert engine.time_s == pytest.approx(0.1)
    finally:
        bench.close()


def test_close_detaches_from_the_engine_and_shuts_the_bus(engine, channel) -> None:
    bus = can.Bus(interface="virtual", channel=channel)
    bench = CanBench(engine, bus)
    assert bench.on_period in engine.observers
    bench.close()
    bench.close()
    assert bench.on_period not in engine.observers
    with pytest.raises(can.CanOperationError):
        bus.send(can.Message(arbitration_id=1, is_extended_id=False))


def test_a_set_point_sent_between_steps_acts_from_the_first_period() -> None:
    from usmdrive.bench.can.messages import encode, load_database
    from usmdrive.protocol import Interpreter

    engine = Engine(params.load())
    interp = Interpreter(engine.firmware)
    channel = "before-tick-test"
    with can.Bus(interface="virtual", channel=channel) as bench_bus, \
            can.Bus(interface="virtual", channel=channel) as host:
        bench = CanBench(engine, bench_bus)
        interp.feed(b"OUTP ON\nSYST:STEP 0.3\n")
        host.send(encode(load_database(), "BENCH_BRAKE_CMD", {"BrakeSetpoint": 0.3}))
        interp.feed(b"SYST:STEP 0.001\n")  # one period
        # the dynamometer's reading of that period already has the new brake on
        torque = float(interp.feed(b"MEAS:TORQ?\n"))
        assert torque == pytest.approx(0.3, abs=1e-3)
        bench.close()
