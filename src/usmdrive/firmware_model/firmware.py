"""The FPGA logic of the drive controller, as the host sees it through the protocol.

:class:`Firmware` is the protocol's :class:`~usmdrive.protocol.Instrument`: it keeps
the register file (:class:`DriveSettings`), executes commands against it, and once per
control period (:meth:`control`) runs the soft-start sequencer, the protection and the
sensor polling and says what the bridges must produce; its PWM modulator
(:class:`~usmdrive.firmware_model.modulator.Modulator`) turns that into the registers
(:meth:`registers`). It never touches a file descriptor and knows time only through the
:class:`EnginePort` it is given.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Protocol

from usmdrive import __version__
from usmdrive.firmware_model.conditions import (
    DriveState,
    operation_condition,
    questionable_condition,
    self_test,
)
from usmdrive.firmware_model.errors import TEXT, DeviceError
from usmdrive.firmware_model.modulator import Modulator
from usmdrive.firmware_model.readings import IDLE, BenchReadings, ChainReadings
from usmdrive.firmware_model.readout import READINGS, reading
from usmdrive.firmware_model.request import BridgeRequest
from usmdrive.firmware_model.sensors import SensorPoller
from usmdrive.firmware_model.sequencer import Sequencer
from usmdrive.firmware_model.settings import RESET, DriveSettings
from usmdrive.firmware_model.speed_ripple import SpeedRipple
from usmdrive.firmware_model.watches import Debounced
from usmdrive.params.firmware import FirmwareParams
from usmdrive.power.pwm import PwmRegisters
from usmdrive.protocol import Command, CommandId, ScpiError
from usmdrive.protocol.status import ConditionRegister
from usmdrive.ranges import range_point

IDENTITY = f"usmdrive,USM-DV emulator,0001,{__version__}"
#: a rotor slower than this at full amplitude counts as standing still, rpm
STALL_RPM = 0.01
#: how long it must stand still before 104 "Rotor stalled" is raised, s
STALL_S = 0.5


def _same(value: object) -> object:
    return value


#: commands that set and query one register-file field: (field, conversion of the argument)
SETTINGS_OF: dict[CommandId, tuple[str, Callable[[object], object]]] = {
    CommandId.SYST_POW: ("supply_on", bool),
    CommandId.PHAS: ("phase_deg", float),  # type: ignore[dict-item]
    CommandId.VOLT: ("voltage_vpp", float),  # type: ignore[dict-item]
    CommandId.MODE: ("mode", _same),
    CommandId.DIR: ("direction", _same),
    CommandId.OUTP: ("output", bool),
    CommandId.OUTP_RAMP: ("ramp_s", float),  # type: ignore[dict-item]
    CommandId.LOAD_TORQ: ("load_torque_nm", float),  # type: ignore[dict-item]
}


class EnginePort(Protocol):
    """What the firmware may ask of the engine that runs it.

    Attributes
    ----------
    ticks : int
        Control periods run since start or ``*RST``.
    dt : float
        The control period, s.
    clock : object or None
        The real-time pacer; None on the virtual clock.
    """

    ticks: int
    dt: float
    clock: object | None

    def time(self) -> float:
        """Simulated time since start or ``*RST``, s."""
        ...

    def step(self, seconds: float) -> None:
        """Advance virtual time (raise ScpiError -221 on the real clock)."""
        ...

    def overruns(self) -> int:
        """Engine steps that missed their wall-clock deadline."""
        ...

    def reset(self) -> None:
        """Motor at rest, simulated time back to zero."""
        ...

    def produced_frequency(self, frequency_hz: float) -> float:
        """The frequency the PWM counter actually produces for a request, Hz."""
        ...


class Firmware:
    """Register file, command execution and the control-period logic.

    Parameters
    ----------
    engine : EnginePort
        Time and reset services of the engine.
    sensors : SensorPoller
        The I2C master polling the current sensors.
    params : FirmwareParams
        Trip level and the thresholds of the supervision (undervoltage, open group).
    modulator : Modulator, optional
        The PWM modulator that turns each period's request into registers
        (:meth:`registers`); without one the firmware only says what it requests.
    """

    def __init__(
        self,
        engine: EnginePort,
        sensors: SensorPoller,
        params: FirmwareParams,
        modulator: Modulator,
    ) -> None:
        self.engine = engine
        self.sensors = sensors
        self.params = params
        self.modulator = modulator
        self.trip_current_a = params.trip_current_a
        #: the bus is below the undervoltage threshold: bridges held off
        self.undervoltage = False
        self._low_bus = Debounced(params.undervoltage_s)
        self._open = [Debounced(params.open_group_s) for _ in range(4)]
        #: length of the last control tick: the time the readings of this one span, s
        self._elapsed_s = 0.0
        self.settings = RESET
        self.sequencer = Sequencer()
        self.sequencer.reset(RESET)
        self.tripped = False
        self.chain = IDLE
        self.bench = BenchReadings()
        #: the velocimeter's readings over the last second, for its ripple
        self.speed_ripple = SpeedRipple()
        self._errors: list[tuple[int, str]] = []
        self._stalled_s = 0.0
        self._stall_reported = False
        #: how long the output has been at full amplitude with the supply on, s
        self._full_s = 0.0
        #: the readings the last period ended with are of a bus behind a closed switch
        self._bus_read = False
        #: SCPI-99 operation and questionable registers; their conditions are set here
        self.operation = ConditionRegister()
        self.questionable = ConditionRegister()
        #: what the conditions were last judged on, and the (operation, questionable)
        #: bits they gave: judged again on the same state they give the same bits
        self._judged: tuple[tuple[object, ...], int, int] | None = None

    def condition_registers(self) -> tuple[ConditionRegister, ConditionRegister]:
        """The operation and the questionable status register (for the protocol layer)."""
        return self.operation, self.questionable

    # -------------------------------------------------------------- errors
    def raise_device_error(self, code: DeviceError) -> None:
        """Queue a device-specific error for the protocol's error queue."""
        self._errors.append((int(code), TEXT[code]))

    def device_errors(self) -> list[tuple[int, str]]:
        out, self._errors = self._errors, []
        return out

    def pending_errors(self) -> tuple[int, ...]:
        """Codes raised and not yet collected by the protocol, oldest first (kept)."""
        return tuple(code for code, _ in self._errors)

    # ------------------------------------------------------ control period
    def observe(self, chain: ChainReadings, bench: BenchReadings) -> None:
        """Take the hardware's readings at the end of a tick (what queries report).

        The status conditions are judged on them, so a condition that held only
        inside one ``SYST:STEP`` still latches its event.
        """
        self._judge(chain, bench)
        self.speed_ripple.record(self.engine.time(), bench.speed_rpm)

    def _judge(self, chain: ChainReadings, bench: BenchReadings) -> None:
        self.chain = chain
        self.bench = bench
        self._update_conditions()

    def control(self, dt: float, chain: ChainReadings, bench: BenchReadings) -> BridgeRequest:
        """One control period of ``dt`` seconds with the latest readings."""
        # judged again for host commands since the tick (the velocimeter read it once)
        self._judge(chain, bench)
        if not self.tripped and max(chain.supply_currents) > self.trip_current_a:
            self.tripped = True
            self.settings = dataclasses.replace(self.settings, output=False)
            self.sequencer.stop_now()
            self.raise_device_error(DeviceError.OVERCURRENT)
        s = self.settings
        events = self.sensors.tick(dt, watch_frozen=s.supply_on and self.sequencer.level > 0.0)
        for _ in events.lost:
            self.raise_device_error(DeviceError.SENSOR_NACK)
        for _ in events.frozen:
            self.raise_device_error(DeviceError.SENSOR_FROZEN)
        # The readings are from the end of the last tick: the supervision judges them
        # over the time since the readings before.
        elapsed, self._elapsed_s = self._elapsed_s, dt
        self._watch_bus(elapsed, chain.bus_voltage_v)
        s = self.settings
        level = self.sequencer.tick(dt, s, enabled=not (self.tripped or self.undervoltage))
        self._watch_stall(dt, level, s.supply_on)
        self._watch_groups(elapsed, level, s, chain)
        self._full_s = self._full_s + dt if level >= 1.0 and s.supply_on else 0.0
        self._bus_read = s.supply_on
        return BridgeRequest(
            mode=self.sequencer.mode,
            direction=self.sequencer.direction,
            amplitude_vpp=level * s.voltage_vpp,
            frequency_hz=s.frequency_hz,
            phase_deg=s.phase_deg,
            supply_on=s.supply_on,
        )

    def registers(self, request: BridgeRequest, bus_v: float) -> PwmRegisters:
        """The PWM registers for this period's ``request``, with the bus at ``bus_v`` (V).

        The modulator decides them from the readings :meth:`control` took and the groups
        the current detection reads open.
        """
        return self.modulator.registers(
            request, bus_v, self.chain, self.groups_reading_open(), self.engine.time()
        )

    def _watch_stall(self, dt: float, level: float, supply_on: bool) -> None:
        # A rotor that stands still for STALL_S at full amplitude is reported once;
        # the report re-arms when it turns again or the output goes off.
        if level >= 1.0 and supply_on and abs(self.bench.speed_rpm) < STALL_RPM:
            self._stalled_s += dt
            if self._stalled_s >= STALL_S and not self._stall_reported:
                self._stall_reported = True
                self.raise_device_error(DeviceError.STALLED)
        else:
            self._stalled_s = 0.0
            self._stall_reported = False

    def _watch_bus(self, elapsed: float, bus_v: float) -> None:
        # Below the threshold for undervoltage_s with the hard switch closed: 106 once,
        # the output switched off and held off until the bus is back (OUTP ON is
        # overridden meanwhile). The debounce covers the period in which the hard
        # switch has just closed and the last reading is still 0 V.
        low = self.settings.supply_on and bus_v < self.params.undervoltage_v
        if self._low_bus.update(elapsed, low):
            self.undervoltage = True
            self.raise_device_error(DeviceError.UNDERVOLTAGE)
        if not low:
            self.undervoltage = False
        if self.undervoltage:
            if self.settings.output:
                self._set(output=False)
            self.sequencer.stop_now()

    def _watch_groups(
        self, elapsed: float, level: float, s: DriveSettings, chain: ChainReadings
    ) -> None:
        # At full drive every connected group draws at least about omega*C0 times its
        # voltage; a group far below that (the bound per volt the board's sense reads on
        # it) is open. A group the bridges give no voltage (a target below the
        # narrowest pulse) is not judged. Reported once per outage; re-armed when the
        # current is back or the drive is no longer full.
        full = level >= 1.0 and s.supply_on and s.voltage_vpp > 0.0 and not self.tripped
        y_min = self.params.open_group_admittance_s
        driven = (self.sequencer.mode.drives_stator,) * 2 + (self.sequencer.mode.drives_rotor,) * 2
        for k, watch in enumerate(self._open):
            sensed = abs(chain.piezo_voltages[k])
            low = (
                full
                and driven[k]
                and sensed >= self.params.voltage_sense_floor_v
                and abs(chain.group_currents[k]) < y_min * sensed
            )
            if watch.update(elapsed, low):
                self.raise_device_error(DeviceError.GROUP_OPEN)

    def _update_conditions(self) -> None:
        """Set the status registers' conditions from the state at the end of a period."""
        s = self.settings
        target = 1.0 if (s.output and not self.tripped) else 0.0
        seq = self.sequencer
        fields = (
            (seq.level != target and not self.tripped and not self.undervoltage)
            or (seq.mode, seq.direction) != (s.mode, s.direction),
            self._full_s,
            self.tripped,
            self.undervoltage,
            max(self.bench.stator_temp_c, self.bench.rotor_temp_c),
            self.sensors.faulty,
            self._stall_reported,
            abs(self.bench.speed_rpm) >= STALL_RPM,
        )
        judged = self._judged
        if (
            judged is not None
            and judged[0] == fields
            and self.operation.condition == judged[1]
            and self.questionable.condition == judged[2]
        ):
            return  # the control period judges the tick's end again: nothing moved
        state = DriveState(*fields)
        operation, questionable = operation_condition(state), questionable_condition(state)
        self.operation.update(operation)
        self.questionable.update(questionable)
        self._judged = (fields, self.operation.condition, self.questionable.condition)

    def groups_reading_open(self) -> tuple[bool, bool, bool, bool]:
        """Per group A, B, A′, B′: its current detection reads it open at the latest
        observation (a driven group drawing far less than its voltage implies), whether
        or not the debounce has reported it yet."""
        return tuple(w.seen for w in self._open)  # type: ignore[return-value]

    def quiescent(self) -> bool:
        """Nothing time-dependent is under way: ramp at its end, no mode change pending.

        A supervision timer that is running (a debounce, a sensor repeating its
        reading) also counts as time-dependent, so its fault is reported on time.
        """
        s = self.settings
        target = 1.0 if (s.output and not self.tripped) else 0.0
        seq = self.sequencer
        watching = (
            self._low_bus.pending or any(w.pending for w in self._open) or self.sensors.suspect
        )
        return (
            seq.level == target
            and (seq.mode, seq.direction) == (s.mode, s.direction)
            and not watching
        )

    def only_ramping(self) -> bool:
        """The soft start or stop is all that moves (no mode change pending, no trip)."""
        s = self.settings
        seq = self.sequencer
        return (
            not self.tripped
            and (seq.mode, seq.direction) == (s.mode, s.direction)
            and seq.level != (1.0 if s.output else 0.0)
        )

    def reset(self) -> None:
        """``*RST``: defaults, output off at once, protection cleared."""
        self.settings = RESET
        self.sequencer.reset(RESET)
        self.tripped = False
        self.undervoltage = False
        self._low_bus.reset()
        for watch in self._open:
            watch.reset()
        self.chain = IDLE
        self.bench = BenchReadings()
        self._full_s = 0.0
        self._bus_read = False
        self._stalled_s = 0.0
        self._stall_reported = False
        self.speed_ripple.clear()

    # ------------------------------------------------------------ commands
    def _set(self, **changes: object) -> None:
        self.settings = dataclasses.replace(self.settings, **changes)  # type: ignore[arg-type]

    def execute(self, command: Command) -> object | None:
        """Execute one parsed command (the protocol has checked types and ranges)."""
        cid, query, args = command.id, command.query, command.args
        s = self.settings
        if cid is CommandId.IDN:
            return IDENTITY
        if cid is CommandId.RST:
            self.reset()
            self.engine.reset()
            return None
        if cid is CommandId.SYST_TIME:
            # From the integer tick count: a whole number of periods, no float noise.
            return range_point(0.0, self.engine.dt, self.engine.ticks)
        if cid is CommandId.SYST_CLOC:
            return "VIRT" if self.engine.clock is None else "REAL"
        if cid is CommandId.TST:
            # The bus is judged on the last reading behind the closed switch; before
            # the first control period after start or *RST there is none.
            return self_test(self.sensors.probe(), s.supply_on and self._bus_read,
                             self.chain.bus_voltage_v, self.params.undervoltage_v)
        if cid is CommandId.SYST_STEP:
            self.engine.step(float(args[0]))  # type: ignore[arg-type]
            return None
        if cid is CommandId.SYST_OVER:
            return self.engine.overruns()
        if cid is CommandId.FREQ:
            if query:
                return self.engine.produced_frequency(s.frequency_hz)
            self._set(frequency_hz=float(args[0]))  # type: ignore[arg-type]
            return None
        if cid is CommandId.OUTP and not query and bool(args[0]):
            # With the supply off the PWM still runs (the bench procedure checks the PWM
            # first, then closes the hard switch); switching on re-arms the protection.
            self.tripped = False
        field = SETTINGS_OF.get(cid)
        if field is not None:
            name, convert = field
            if query:
                return getattr(s, name)
            self._set(**{name: convert(args[0])})
            return None
        return self._measure(cid, args)

    def _measure(self, cid: CommandId, args: tuple[object, ...]) -> object:
        if cid is CommandId.MEAS_SPE_RIPP:
            return self.speed_ripple.ripple_pct()
        if cid in READINGS:
            produced = self.engine.produced_frequency(self.settings.frequency_hz)
            which = args[0] if args else None
            return reading(cid, which, self.bench, self.chain, self.sensors.currents, produced)
        raise ScpiError(-113, detail=f"no firmware handler for {cid.value}")
