"""What a state query reads: the engine's state at the end of its last tick, frozen.

The engine thread publishes a :class:`StateSnapshot` when a tick (or a command, or a
companion port's work) that held the engine ends; the thread serving the host answers
the queries of :data:`SNAPSHOT_QUERIES` from the latest one without waiting for the
engine. A snapshot holds only immutable values (the readings and the register file
are frozen dataclasses), so it is published by one reference assignment and never
changes after.
"""

from __future__ import annotations

from dataclasses import dataclass

from usmdrive.firmware_model import BenchReadings, ChainReadings, DriveSettings
from usmdrive.firmware_model.firmware import IDENTITY, SETTINGS_OF
from usmdrive.firmware_model.readout import READINGS, reading
from usmdrive.protocol import Command, CommandId
from usmdrive.ranges import range_point
from usmdrive.sim.engine import Engine

#: queries answered from a snapshot: pure reads of the register file and the readings
SNAPSHOT_QUERIES = (
    READINGS
    | frozenset(SETTINGS_OF)
    | frozenset(
        {
            CommandId.IDN,
            CommandId.FREQ,
            CommandId.SYST_TIME,
            CommandId.SYST_CLOC,
            CommandId.SYST_OVER,
        }
    )
)


@dataclass(frozen=True, slots=True)
class StateSnapshot:
    """The state queries see, as one tick (or command) left it.

    Attributes
    ----------
    ticks : int
        Control periods run since start or ``*RST``.
    dt : float
        Control period, s.
    virtual : bool
        The clock is the virtual one.
    overruns : int
        Engine steps that missed their wall-clock deadline.
    settings : DriveSettings
        The register file.
    bench : BenchReadings
        The bench instruments' readings.
    chain : ChainReadings
        The driver board's readings.
    currents : tuple of float
        Bridge currents from the I2C sensors (stator, rotor), A.
    produced_hz : float
        The frequency the PWM counter produces for the setting, Hz.
    """

    ticks: int
    dt: float
    virtual: bool
    overruns: int
    settings: DriveSettings
    bench: BenchReadings
    chain: ChainReadings
    currents: tuple[float, float]
    produced_hz: float

    def answer(self, command: Command) -> object:
        """The value the firmware would give the query ``command`` (one of
        :data:`SNAPSHOT_QUERIES`) in the state this snapshot froze."""
        cid = command.id
        if cid in READINGS:
            which = command.args[0] if command.args else None
            return reading(cid, which, self.bench, self.chain, self.currents, self.produced_hz)
        field = SETTINGS_OF.get(cid)
        if field is not None:
            return getattr(self.settings, field[0])
        if cid is CommandId.FREQ:
            return self.produced_hz
        if cid is CommandId.SYST_TIME:
            return range_point(0.0, self.dt, self.ticks)
        if cid is CommandId.SYST_CLOC:
            return "VIRT" if self.virtual else "REAL"
        if cid is CommandId.SYST_OVER:
            return self.overruns
        if cid is CommandId.IDN:
            return IDENTITY
        raise ValueError(f"{cid.value}? is not answered from a snapshot")


def take_snapshot(engine: Engine) -> StateSnapshot:
    """Freeze what the state queries read of ``engine`` now (call it holding the engine)."""
    firmware = engine.firmware
    settings = firmware.settings
    currents = firmware.sensors.currents
    return StateSnapshot(
        ticks=engine.ticks,
        dt=engine.dt,
        virtual=engine.clock is None,
        overruns=engine.overruns(),
        settings=settings,
        bench=firmware.bench,
        chain=firmware.chain,
        currents=(currents[0], currents[1]),
        produced_hz=engine.produced_frequency(settings.frequency_hz),
    )
