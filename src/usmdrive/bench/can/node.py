"""The bench as a CAN node: instrument readings broadcast, brake set point received.

:class:`CanBench` talks to any python-can bus. Run as one of the engine's observers
(called after every control tick), it first takes the frames the bus has received,
then sends every broadcast that fell due, in simulated time, during the tick. It
never raises out of the observer: a frame it cannot use is counted, a bus that
refuses a frame is counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import can
from cantools.database.can import Database

from usmdrive.bench.can.errors import CanFrameError
from usmdrive.bench.can.messages import (
    BRAKE_CMD,
    BROADCAST,
    SPEED,
    STATUS,
    TEMPS,
    TORQUE,
    cycle_times_s,
    decode,
    encode,
    load_database,
)
from usmdrive.bench.can.schedule import BroadcastSchedule
from usmdrive.protocol import Command, CommandId
from usmdrive.protocol.commands import SPECS

if TYPE_CHECKING:
    from usmdrive.sim import Engine

#: counters in the status message wrap at their 16-bit width
COUNTER_MODULUS = 1 << 16
#: the alive counter wraps at its 8-bit width
ALIVE_MODULUS = 1 << 8
#: frames taken from the bus per poll at most (a flooding sender cannot stall the engine)
POLL_LIMIT = 1000


def brake_range_nm() -> tuple[float, float]:
    """Admissible brake set point, N·m: the protocol's ``LOAD:TORQ`` range (one register)."""
    param = SPECS[CommandId.LOAD_TORQ].param
    return float(param.low), float(param.high)  # type: ignore[union-attr]


@dataclass
class BenchCounters:
    """What the bench node has done since it started.

    Attributes
    ----------
    brake_accepted : int
        Brake set points taken from the bus.
    brake_rejected : int
        Well-formed brake set points ignored as out of range.
    frames_malformed : int
        Frames with the brake command's identifier that could not be decoded (wrong
        length, remote or error frame, wrong identifier kind).
    frames_foreign : int
        Frames with identifiers the bench does not receive (ignored, as a node would).
    last_brake_rejected : bool
        The latest brake frame (well formed or not) was not taken.
    frames_sent : int
        Broadcast frames handed to the bus.
    send_errors : int
        Broadcast frames the bus refused or that could not be encoded.
    receive_errors : int
        Failed reads from the bus.
    status_sent : int
        Status frames sent (the alive counter is this modulo 256).
    """

    brake_accepted: int = 0
    brake_rejected: int = 0
    frames_malformed: int = 0
    frames_foreign: int = 0
    last_brake_rejected: bool = False
    frames_sent: int = 0
    send_errors: int = 0
    receive_errors: int = 0
    status_sent: int = 0


class CanBench:
    """The bench's instruments on a CAN bus.

    Parameters
    ----------
    engine : Engine
        The running emulator: its bench, thermal state, firmware register file.
    bus : can.BusABC
        Any python-can bus (``virtual``, ``socketcan``, the SLCAN adapter's end). The
        bench does not own it until :meth:`close`, which shuts it down.
    database : Database, optional
        The message database (the shipped DBC by default).
    attach : bool
        Register :meth:`on_period` as an engine observer now.

    Notes
    -----
    A brake set point goes to the drive's ``LOAD:TORQ`` register, which the engine
    turns into the dynamometer's brake (plus any scenario disturbance) at every tick,
    and to ``engine.bench.brake_nm`` at once. ``LOAD:TORQ?`` on the host port reads it
    back; ``*RST`` clears it, as it clears a set point written over SCPI.
    """

    def __init__(self, engine: Engine, bus: can.BusABC, *, database: Database | None = None,
                 attach: bool = True) -> None:
        self.engine = engine
        self.bus = bus
        self.database = database if database is not None else load_database()
        self.schedule = BroadcastSchedule(cycle_times_s(self.database, BROADCAST),
                                          origin_s=engine.time_s)
        self.counters = BenchCounters()
        self._brake_id = self.database.get_message_by_name(BRAKE_CMD).frame_id
        self._last_time_s = engine.time_s
        self._attached = False
        self._closed = False
        if attach:
            self.attach()

    # ------------------------------------------------------------- wiring
    def attach(self) -> None:
        """Run after every engine tick (idempotent)."""
        if not self._attached:
            self.engine.observers.append(self.on_period)
            self.engine.before_tick.append(self._poll_before_tick)
            self._attached = True

    def detach(self) -> None:
        """Stop running after engine ticks (idempotent)."""
        if self._attached:
            self.engine.observers.remove(self.on_period)
            self.engine.before_tick.remove(self._poll_before_tick)
            self._attached = False

    def close(self) -> None:
        """Detach from the engine and shut the bus down; idempotent."""
        if self._closed:
            return
        self._closed = True
        self.detach()
        self.bus.shutdown()

    # ------------------------------------------------------- per tick
    def on_period(self, engine: Engine) -> None:
        """Engine observer: send the broadcasts now due (received frames are taken
        before each tick, by :meth:`_poll_before_tick`)."""
        self.broadcast()

    def _poll_before_tick(self, engine: Engine) -> None:
        """Frames received since the last tick act on this one (a set point sent
        between two ``SYST:STEP`` is in force from the first period of the next)."""
        self.poll()

    def poll(self) -> int:
        """Handle the frames the bus holds (at most POLL_LIMIT); returns how many."""
        handled = 0
        while handled < POLL_LIMIT:
            try:
                frame = self.bus.recv(timeout=0.0)
            except can.CanError:
                self.counters.receive_errors += 1
                break
            if frame is None:
                break
            self.handle(frame)
            handled += 1
        return handled

    def handle(self, frame: can.Message) -> None:
        """Act on one received frame: a valid brake set point is applied, others counted."""
        if frame.arbitration_id != self._brake_id:
            self.counters.frames_foreign += 1
            return
        try:
            _, values = decode(self.database, frame)
        except CanFrameError:
            self.counters.frames_malformed += 1
            self.counters.last_brake_rejected = True
            return
        self.set_brake(values["BrakeSetpoint"])

    def set_brake(self, brake_nm: float) -> bool:
        """Apply a brake set point if it is in range; returns whether it was taken."""
        low, high = brake_range_nm()
        if not low <= brake_nm <= high:
            self.counters.brake_rejected += 1
            self.counters.last_brake_rejected = True
            return False
        engine = self.engine
        engine.firmware.execute(Command(CommandId.LOAD_TORQ, False, (float(brake_nm),)))
        engine.bench.brake_nm = float(brake_nm) + engine.scenario.load(engine.time_s)
        self.counters.brake_accepted += 1
        self.counters.last_brake_rejected = False
        return True

    def broadcast(self) -> int:
        """Send every broadcast due by the engine's time; returns how many went out."""
        now = self.engine.time_s
        if now < self._last_time_s:
            self.schedule.restart(0.0)  # *RST: simulated time starts again from zero
        self._last_time_s = now
        sent = 0
        for stamp, name in self.schedule.due(now):
            try:
                frame = self.frame(name, stamp)
                self.bus.send(frame)
            except (can.CanError, CanFrameError):
                self.counters.send_errors += 1
                continue
            self.counters.frames_sent += 1
            sent += 1
        return sent

    # ------------------------------------------------------------ frames
    def signals(self, name: str) -> dict[str, float]:
        """The values message ``name`` carries now (physical units)."""
        engine = self.engine
        if name == SPEED:
            return {"Speed": engine.measurements()[0]}
        if name == TORQUE:
            _speed_rpm, torque_nm, power_w, *_ = engine.measurements()
            return {"Torque": torque_nm, "Brake": engine.bench.brake_nm, "Power": power_w}
        if name == TEMPS:
            temps = engine.thermal.temps
            return {"StatorTemp": float(temps[0]), "RotorTemp": float(temps[1]),
                    "AmbientTemp": engine.bench.ambient_c}
        if name == STATUS:
            c = self.counters
            settings = engine.firmware.settings
            return {
                "AliveCounter": c.status_sent % ALIVE_MODULUS,
                "BrakeAccepted": c.brake_accepted % COUNTER_MODULUS,
                "BrakeRejected": c.brake_rejected % COUNTER_MODULUS,
                "FramesMalformed": c.frames_malformed % COUNTER_MODULUS,
                "OutputOn": float(settings.output),
                "SupplyOn": float(settings.supply_on),
                "Tripped": float(engine.firmware.tripped),
                "LastBrakeRejected": float(c.last_brake_rejected),
            }
        raise CanFrameError(f"the bench does not send {name}")

    def frame(self, name: str, stamp_s: float) -> can.Message:
        """One frame of message ``name`` with the present values, stamped ``stamp_s``."""
        frame = encode(self.database, name, self.signals(name), timestamp=stamp_s)
        if name == STATUS:
            self.counters.status_sent += 1
        return frame
