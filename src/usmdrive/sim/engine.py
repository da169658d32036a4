"""The engine: firmware, power chain and plant stepped together in simulated time.

The engine only schedules. Each tick of one or more control periods
(``firmware.control_period_s``) it asks the firmware what the bridges must produce and
for the PWM registers that make it (:mod:`usmdrive.firmware_model.modulator`), the
power chain for the four piezo voltages given the plant's load (the envelope stage, or
the switch-exact one), the plant to advance with them, and the bench instruments and
the current sensors to read the new state. How many periods a tick spans is
:class:`~usmdrive.sim.ticks.TickLengths`'s to say. Simulated time is the only time the
models know; the clock decides when it advances.

Injected faults (``engine.faults``, see :mod:`usmdrive.faults`) are asked for at a few
fixed points of a tick: the bus voltage, the brake's holding torque, which piezo
groups are connected and the chain that really drives them, the bridges' supply
current, and the vibrators' tuning. The firmware is never told; it measures.
"""

from __future__ import annotations

import enum
import time
from collections.abc import Callable

import numpy as np

from usmdrive.bench import Bench
from usmdrive.faults.injector import FaultInjector
from usmdrive.firmware_model import (
    BenchReadings,
    ChainReadings,
    Firmware,
    Modulator,
    SensorPoller,
)
from usmdrive.firmware_model.readings import IDLE
from usmdrive.params import Params
from usmdrive.plant import Drive, Motor, Outputs
from usmdrive.plant.thermal import ThermalNetwork
from usmdrive.power.envelope import EnvelopeChain
from usmdrive.power.i2c import I2cBus
from usmdrive.power.ina226 import sensor_calibration, vibrator_sensors
from usmdrive.power.pwm import PwmRegisters, period_counts_for, produced_frequency
from usmdrive.protocol import ScpiError
from usmdrive.sim.clock import ClockKind, RealClock
from usmdrive.sim.envelope_stage import EnvelopeStage
from usmdrive.sim.heating import Heating
from usmdrive.sim.scenario import Scenario
from usmdrive.sim.switch_stage import SwitchStage
from usmdrive.sim.ticks import TickLengths, periods_to_breakpoint

__all__ = ["Engine", "Fidelity"]


class Fidelity(enum.Enum):
    """Which power-chain model the engine runs."""

    ENVELOPE = "envelope"
    SWITCH = "switch"


class Engine:
    """Firmware + power chain + plant + bench, advanced one control tick at a time
    (one control period, or several in quiet stretches).

    Parameters
    ----------
    params : Params
        The parameter set.
    clock : ClockKind
        ``VIRTUAL`` (advances on :meth:`step` only) or ``REAL`` (see :meth:`run_due`).
    fidelity : Fidelity
        Power-chain model: phasor envelope (default) or switch-exact.
    scenario : Scenario, optional
        Bench profiles (disturbance load, ambient) and start conditions.
    seed : int
        Seed of the sensors' noise.
    wall : callable
        Monotonic wall clock for the real clock, s.
    """

    def __init__(
        self,
        params: Params,
        clock: ClockKind = ClockKind.VIRTUAL,
        *,
        fidelity: Fidelity = Fidelity.ENVELOPE,
        scenario: Scenario | None = None,
        seed: int = 0,
        wall: Callable[[], float] = time.monotonic,
    ) -> None:
        self.scenario = scenario or Scenario()
        params = self.scenario.apply(params)
        self.params = params
        self.fidelity = fidelity
        self.dt = params.firmware.control_period_s
        self.clock = RealClock(self.dt, wall) if clock is ClockKind.REAL else None
        self.motor = Motor(params.plant)
        start_c = self.scenario.initial_temp_c
        self.thermal = ThermalNetwork(
            params.thermal, start_c if start_c is not None else params.bench.ambient_temp_c
        )
        self._heating = Heating(params, self.thermal)
        self.chain = EnvelopeChain.from_params(params)
        self.bench = Bench(params.bench)
        self.i2c = I2cBus()
        self.sensors = vibrator_sensors(params.power.sensor, np.random.default_rng(seed))
        for sensor in self.sensors:
            self.i2c.attach(sensor)
        lsb, cal = sensor_calibration(params.power.sensor)
        poller = SensorPoller(
            self.i2c,
            (params.power.sensor.stator_address, params.power.sensor.rotor_address),
            lsb,
            cal,
            params.firmware.sensor_config,
            params.firmware.sensor_poll_s,
            frozen_polls=params.firmware.sensor_frozen_polls,
            recovery_attempts=params.firmware.i2c_recovery_attempts,
        )
        #: the firmware's PWM modulator; the chain model is its knowledge of the board
        self.modulator = Modulator(self.chain, params.firmware)
        self.firmware = Firmware(self, poller, params.firmware, self.modulator)
        self._clk_hz = params.power.pwm.clock_hz
        self._ticks = TickLengths(self.dt, self._clk_hz)
        #: called with the engine after every tick, which spans ``periods`` control
        #: periods (1, or more in quiet stretches): telemetry, tests
        self.observers: list[Callable[[Engine], None]] = []
        #: polled between ticks of a SYST:STEP; True cuts the step short (a serve loop
        #: that was asked to stop must not wait for minutes of simulation first)
        self.interrupted: Callable[[], bool] = lambda: False
        #: called with the engine before every tick (inputs that arrived meanwhile: a
        #: bus's received frames act on the tick they arrive before)
        self.before_tick: list[Callable[[Engine], None]] = []
        #: injected hardware faults (see usmdrive.faults); they survive *RST
        self.faults = FaultInjector(self)
        self._reset_state()

    def _reset_state(self) -> None:
        self.motor.reset()
        self._switch = (
            SwitchStage(self.params, self.motor) if self.fidelity is Fidelity.SWITCH else None
        )
        self._envelope = EnvelopeStage(self.motor)
        self.modulator.reset()
        self._ticks.reset()
        self.time_s = 0.0
        self.ticks = 0
        self._drive = Drive(2 * np.pi * 47500.0, 0j, 0j, 0j, 0j, 0.0)
        self._chain_readings: ChainReadings = IDLE
        self._outputs: Outputs | None = None
        self._bench_readings = BenchReadings(
            stator_temp_c=float(self.thermal.temps[0]),
            rotor_temp_c=float(self.thermal.temps[1]),
        )
        self.firmware.observe(self._chain_readings, self._bench_readings)
        if self.clock is not None:
            self.clock.restart(0.0)

    # ------------------------------------------------------------ EnginePort
    def time(self) -> float:
        return self.time_s

    def step(self, seconds: float) -> None:
        """Advance virtual time by ``seconds`` (whole control periods, rounded)."""
        if self.clock is not None:
            raise ScpiError(-221, detail="SYST:STEP needs the virtual clock")
        remaining = max(1, round(seconds / self.dt))
        while remaining > 0:
            if self.interrupted():
                return  # the server is stopping: time stays where it got to
            limit = periods_to_breakpoint(self.scenario, self.time_s, self.dt)
            periods = self._ticks.periods(
                self.firmware, self.time_s, self.modulator.settle_due_s(), limit
            )
            periods = min(remaining, periods)
            self.tick(periods)
            remaining -= periods

    def overruns(self) -> int:
        return self.clock.overruns if self.clock is not None else 0

    def reset(self) -> None:
        self._reset_state()

    def produced_frequency(self, frequency_hz: float) -> float:
        return produced_frequency(period_counts_for(frequency_hz, self._clk_hz), self._clk_hz)

    @property
    def switch_exact(self) -> bool:
        """The power chain is the switch-exact one."""
        return self.fidelity is Fidelity.SWITCH

    # ------------------------------------------------------------- stepping
    def run_due(self, budget_s: float = 3e-4) -> float:
        """Real clock: run the steps that are due, for at most ``budget_s`` wall seconds.

        Returns the wall seconds until the next step is due (0 if still behind), so a
        server loop can interleave I/O with engine work.
        """
        assert self.clock is not None
        start = time.perf_counter()
        while self.clock.due(self.time_s):
            self.tick()
            if time.perf_counter() - start > budget_s:
                return 0.0
        return self.clock.wait_s(self.time_s)

    def tick(self, periods: int = 1) -> None:
        """One control tick of ``periods`` control periods (1 but in quiet stretches)."""
        for hook in self.before_tick:
            hook(self)
        dt = self.dt * periods
        speed_before = float(self.motor.x[8])
        request = self.firmware.control(dt, self._chain_readings, self._bench_readings)
        self._set_bench(self.time_s + dt)
        bus_v = self._bus_voltage(request.supply_on)
        registers = self.firmware.registers(request, bus_v)
        omega = self.chain.omega(registers.period_counts)
        connected = self.faults.connected()  # 0 for an open piezo group
        drive, supply, sensed = self._power_and_plant(
            dt, periods, registers, bus_v, omega, connected
        )
        self._drive = drive
        out = self._outputs = self.motor.outputs(drive)
        supply = self.faults.supply_currents(supply, registers, bus_v, request.amplitude_vpp)
        self._chain_readings = self._read_chain(dt, sensed, out, connected, supply, bus_v)
        if self._heating.add(dt, self.motor, drive, out, self.bench.ambient_c):
            self.retune()
        self._bench_readings = self.bench.read(out, self.thermal.temps)
        self.ticks += periods
        self.time_s = self.ticks * self.dt  # whole periods: no drift by rounding
        self.firmware.observe(self._chain_readings, self._bench_readings)  # at the tick's end
        self._ticks.ran(
            self.firmware, periods, self.modulator.change, speed_before, float(self.motor.x[8])
        )
        for observer in self.observers:
            observer(self)

    def _bus_voltage(self, supply_on: bool) -> float:
        """The bridges' supply behind the hard switch, V (a sag fault lowers it)."""
        if not supply_on:
            return 0.0
        return self.faults.bus_voltage(self.params.power.bridge.bus_voltage_v)

    def _read_chain(
        self,
        dt: float,
        sensed: np.ndarray,
        out: Outputs,
        connected: np.ndarray,
        supply: tuple[float, float],
        bus_v: float,
    ) -> ChainReadings:
        """The current sensors fed the tick's supply currents, and the board's readings."""
        for sensor, current in zip(self.sensors, supply, strict=True):
            sensor.feed(dt, current, bus_v)
        group = np.array(out.group_currents) * connected  # an open lead carries nothing
        return ChainReadings(
            piezo_voltages=tuple(sensed.tolist()),  # type: ignore[arg-type]
            group_currents=tuple(group.tolist()),  # type: ignore[arg-type]
            supply_currents=supply,
            bus_voltage_v=bus_v,
        )

    def _set_bench(self, end_s: float) -> None:
        """The brake (host set point, scenario disturbance, a jam) and the ambient at the
        tick's end (the plant interpolates the brake across the tick)."""
        self.bench.brake_nm = (
            self.firmware.settings.load_torque_nm
            + self.scenario.load(end_s)
            + self.faults.holding_torque_nm()
        )
        if self.scenario.ambient is not None:
            self.bench.ambient_c = self.scenario.ambient(end_s)

    def _power_and_plant(
        self,
        dt: float,
        periods: int,
        registers: PwmRegisters,
        bus_v: float,
        omega: float,
        connected: np.ndarray,
    ) -> tuple[Drive, tuple[float, float], np.ndarray]:
        """The power chain's voltages with the plant advanced on them: the drive at the
        tick's end, the bridges' supply currents (A), the sensed voltage phasors (V)."""
        if self._switch is not None:
            drive, supply = self._switch.advance(
                self.time_s + dt, registers, bus_v, omega, self.bench.brake_nm
            )
            return drive, supply, np.array(drive[1:5], complex)
        if self._outputs is None:  # the plant's outputs at the end of the last period
            self._outputs = self.motor.outputs(self._drive)
        # the hardware is the firmware's model of it unless a fault changed it
        hardware = self.faults.hardware_chain(self.chain)
        return self._envelope.advance(
            dt,
            periods,
            self._drive,
            self._outputs,
            registers,
            bus_v,
            omega,
            self.bench.brake_nm,
            connected,
            hardware,
        )

    def retune(self) -> None:
        """Re-derive the vibrators' resonance and damping from the temperature.

        A resonance fault (``usmdrive.faults``) shifts the parameters first, so it goes
        the way the thermal drift goes.
        """
        plant = self.params.plant
        stator, rotor = self.faults.tuned(plant.stator, plant.rotor)
        self.motor.stator, self.motor.rotor = self._heating.vibrators(stator, rotor)

    def hardware_changed(self) -> None:
        """A fault changed the hardware: the next tick solves the chain and the
        feed-forward afresh and runs a single control period."""
        self.modulator.start_afresh()
        self._envelope.invalidate()
        self._ticks.hardware_changed()

    @property
    def piezo_voltages(self) -> tuple[complex, complex, complex, complex]:
        """Fundamental phasors of the A, B, A', B' piezo voltages the plant last saw, V."""
        d = self._drive
        return (d.va, d.vb, d.vap, d.vbp)

    def measurements(self) -> tuple[float, ...]:
        """The telemetry columns: speed, torque, power, sensor currents, frequency, Vpp."""
        b = self._bench_readings
        cur = self.firmware.sensors.currents
        vpp = 2.0 * abs(self._drive.va if self._drive.va else self._drive.vap)
        return (
            b.speed_rpm,
            b.torque_nm,
            b.power_w,
            cur[0],
            cur[1],
            self.produced_frequency(self.firmware.settings.frequency_hz),
            vpp,
        )
