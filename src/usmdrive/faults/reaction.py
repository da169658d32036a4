"""Reaction times of the firmware to injected faults, in simulated time.

:func:`reaction_time` injects a fault into a running engine and advances it one control
period at a time until the firmware has raised the expected device error;
:func:`reaction_figures` does that for every fault from the same running start
(``OUTP ON`` in STAT, 0.3 s settled) and returns the figures PROTOCOL.md quotes.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from usmdrive.errors import SimulationError
from usmdrive.faults.kinds import (
    BridgeShort,
    Fault,
    Group,
    GroupOpen,
    I2cStuck,
    RotorJam,
    SensorFrozen,
    SensorNack,
    SupplySag,
)
from usmdrive.faults.ports import ErrorSource, RunningEngine
from usmdrive.firmware_model.errors import DeviceError
from usmdrive.params import Params
from usmdrive.protocol import Instrument, Interpreter, Vibrator

#: the running start every figure is measured from (host commands)
RUNNING = b"OUTP ON;:SYST:STEP 0.3\n"


def time_until(engine: RunningEngine, done: Callable[[], bool], timeout_s: float) -> float:
    """Advance ``engine`` one control period at a time until ``done()``; seconds taken.

    Raises
    ------
    SimulationError
        If ``done()`` is still false after ``timeout_s``.
    """
    start = engine.time()
    while not done():
        if engine.time() - start >= timeout_s - 1e-12:
            raise SimulationError(f"no reaction within {timeout_s} s")
        engine.step(engine.dt)
    return engine.time() - start


def reaction_time(
    engine: RunningEngine, fault: Fault, code: DeviceError, timeout_s: float = 5.0
) -> float:
    """Inject ``fault`` now and measure the simulated time until ``code`` is raised, s."""
    raised_before = len(engine.firmware.pending_errors())
    engine.faults.inject(fault)
    return time_until(
        engine, lambda: code in engine.firmware.pending_errors()[raised_before:], timeout_s
    )


#: (name, fault, expected code) of each figure
CASES: tuple[tuple[str, Fault, DeviceError], ...] = (
    ("sensor_nack", SensorNack(Vibrator.STAT), DeviceError.SENSOR_NACK),
    ("i2c_stuck", I2cStuck(), DeviceError.SENSOR_NACK),
    ("sensor_frozen", SensorFrozen(Vibrator.STAT), DeviceError.SENSOR_FROZEN),
    ("bridge_short", BridgeShort(Group.A), DeviceError.OVERCURRENT),
    ("group_open", GroupOpen(Group.B), DeviceError.GROUP_OPEN),
    ("supply_sag_8v5", SupplySag(8.5), DeviceError.UNDERVOLTAGE),
    ("rotor_jam", RotorJam(), DeviceError.STALLED),
)


class HostedFirmware(Instrument, ErrorSource, Protocol):
    """A firmware a host talks to through the protocol, whose errors are watched."""


class HostedEngine(RunningEngine, Protocol):
    """A running engine whose firmware a host can talk to."""

    @property
    def firmware(self) -> HostedFirmware:
        """The engine's firmware."""
        ...


def reaction_figures(
    engine_for: Callable[[Params], HostedEngine], params: Params | None = None
) -> dict[str, float]:
    """Simulated seconds from injection to the firmware's error, per fault (virtual clock).

    Parameters
    ----------
    engine_for : callable
        Builds a fresh engine on a parameter set (``usmdrive.sim.Engine``).
    params : Params, optional
        The parameter set (default: the published motor).
    """
    from usmdrive import params as parameter_sets

    p = params or parameter_sets.load()
    out: dict[str, float] = {}
    for name, fault, code in CASES:
        engine = engine_for(p)
        Interpreter(engine.firmware).feed(RUNNING)
        out[name] = reaction_time(engine, fault, code)
    return out
