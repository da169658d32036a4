"""Fixtures of the CAN bench tests: an engine, a bench node and a listener on a virtual bus."""

from __future__ import annotations

import uuid
from collections.abc import Iterator

import can
import pytest

from usmdrive import params
from usmdrive.bench.can import CanBench, load_database
from usmdrive.protocol import Command, CommandId
from usmdrive.sim import Engine


@pytest.fixture(scope="session")
def database():
    return load_database()


@pytest.fixture
def channel() -> str:
    """A virtual-bus channel name no other test uses (channels are process-wide)."""
    return f"bench-{uuid.uuid4().hex}"


@pytest.fixture
def engine() -> Engine:
    return Engine(params.load())


@pytest.fixture
def bench_bus(engine: Engine, channel: str) -> Iterator[tuple[CanBench, can.BusABC]]:
    """A CanBench on a virtual bus and a second (host) node on the same channel."""
    bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    host = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    bench = CanBench(engine, bus)
    try:
        yield bench, host
    finally:
        bench.close()
        host.shutdown()


def drain(bus: can.BusABC) -> list[can.Message]:
    """Every frame the bus holds now."""
    frames = []
    while (frame := bus.recv(timeout=0.0)) is not None:
        frames.append(frame)
    return frames


def output_on(engine: Engine) -> None:
    engine.firmware.execute(Command(CommandId.OUTP, False, (True,)))
