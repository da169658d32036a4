"""The engine: firmware, power chain and plant stepped together in simulated time.

Each control period (``firmware.control_period_s``) the firmware decides what the
bridges produce, its feed-forward turns that into PWM registers (and, once the drive
has settled, its amplitude control trims the pulse widths against the sensed voltages),
the power chain turns the registers into the four piezo voltages (given the plant's
motional currents), and the plant advances with those voltages, ramped linearly across
the period. The bench instruments and the current sensors then read the new state.
Simulated time is the only time the models know; the clock decides when it advances.

Injected faults (``engine.faults``, see :mod:`usmdrive.faults`) are asked for at a few
fixed points of a tick: the bus voltage, the brake's holding torque, which piezo
groups are connected and the chain that really drives them, the bridges' supply
current, and the vibrators' tuning. The firmware is never told; it measures.
"""

from __future__ import annotations

import bisect
import cmath
import dataclasses
import enum
import math
import time
from collections.abc import Callable

import numpy as np

from usmdrive.bench import Bench
from usmdrive.faults.injector import FaultInjector
from usmdrive.firmware_model import BenchReadings, ChainReadings, Firmware, SensorPoller
from usmdrive.firmware_model.firmware import BridgeRequest
from usmdrive.firmware_model.readings import IDLE
from usmdrive.params import Params
from usmdrive.plant import Drive, Motor, Outputs
from usmdrive.plant.thermal import ThermalNetwork, drifted, heat_sources
from usmdrive.plant.vibrator import Vibrator
from usmdrive.power.envelope import (
    NARROW_FRACTION,
    EnvelopeChain,
    FeedForward,
    target_phasors,
)
from usmdrive.power.i2c import I2cBus
from usmdrive.power.ina226 import sensor_calibration, vibrator_sensors
from usmdrive.power.pwm import (
    PwmRegisters,
    channel_settings,
    dead_counts_for,
    period_counts_for,
    produced_frequency,
)
from usmdrive.protocol import ScpiError
from usmdrive.sim.clock import ClockKind, RealClock
from usmdrive.sim.scenario import Scenario
from usmdrive.sim.switch_stage import SwitchStage

#: relative amplitude change that makes the feed-forward recompute the registers
AMPLITUDE_TOL = 5e-3
#: amplitude ratio to the last full feed-forward within which a ramp step is scaled
RAMP_WINDOW = (0.8, 1.25)
#: temperature the parameter set's resonances and damping are stated at, degC
REFERENCE_TEMP_C = 25.0
#: temperature change that re-derives the vibrators' resonance and damping, K
TEMP_STEP_K = 0.02
#: simulated time over which the losses are summed before the thermal network steps, s
THERMAL_STEP_S = 0.05
#: control periods one tick may span while a soft start or stop is all that moves
RAMP_PERIODS = 10
#: control periods one tick may span in a quiet stretch of virtual time (200: the chain
#: benchmark's readings at its four load points moved by at most 0.2 % against single
#: periods, the same as with 100)
MACRO_PERIODS = 200
#: relative speed change (rad/s floor of 1) one tick of a quiet stretch may span
QUIET_CHANGE = 1e-4
#: relative change of the (amplitude-scaled) motional current that ends ramp scaling
RAMP_MOTIONAL_TOL = 0.1
#: a group's sensed voltage off the ramp's last step by more than this (relative, or
#: RAMP_TRACK_FLOOR_V) re-anchors the ramp: scaling carries an anchor's miss to the
#: ramp's end (an anchor takes the load as it was a period before)
RAMP_TRACK_TOL = 3e-3
RAMP_TRACK_FLOOR_V = 0.3
#: a group's phase off its target by more than this re-anchors the ramp too (the scaled
#: steps keep the anchor's trims; as the rotor sped up, a stator group's voltage turned
#: by 1.1 degrees over the ramp's last tenth), rad. With 0.5 % and 0.5 degrees the two
#: engines differed by up to 1.3 % of full scale through a soft start, with 0.3 by 0.85 %.
RAMP_TRACK_RAD = math.radians(0.3)
#: relative change of a group's voltage per control period past which its mode is taken
#: as still settling at the tick's end (a soft start moves 1-2 % a period; a hard start
#: or stop all of it in one)
SETTLED_STEP = 0.1
#: relative change of the motional currents that triggers a full chain solve
MOTIONAL_TOL = 1e-2
#: relative change of the motional currents that redoes the full chain solve (its
#: dead-time diodes follow the current; a coarser tolerance shows as small jumps)
SOLVE_TOL = 3e-3
#: pulse-width error, in counts of the ideal bridge's law, past which the amplitude loop
#: corrects a channel: above half a count, so a corrected width does not toggle with its
#: neighbour (the band also grows to over half of what one count was seen to do)
LOOP_HYSTERESIS_COUNTS = 0.75
#: largest relative amplitude correction the loop may make against the full
#: feed-forward (it trims the feed-forward's drift; it does not replace it)
LOOP_AUTHORITY = 0.05
#: time the registers must have been held before the loop acts, s: several envelope
#: time constants of the modes, so it acts on a settled voltage (acting each period on
#: a voltage still settling from the last change made a limit cycle after a load step)
LOOP_SETTLE_S = 0.02
#: relative amplitude error of a group's settled voltage past which the feed-forward is
#: redone rather than trimmed
LOOP_REDO = 0.02
#: phase error of a group's voltage, degrees, past which the feed-forward is redone (the
#: loop trims widths only; the feed-forward's trims set the phases)
LOOP_PHASE_DEG = 1.0
LOOP_PHASE_RAD = math.radians(LOOP_PHASE_DEG)
LOOP_PHASE_SIN = math.sin(LOOP_PHASE_RAD)
#: range of believable effects of one count, in counts of the ideal bridge's law (one
#: count was seen to do 5.5 times the law under 0.3 N*m near resonance; with 4 as the
#: ceiling the loop could not learn it and toggled between two widths every tick)
LOOP_GAIN_RANGE = (0.25, 8.0)


def _moved(new: np.ndarray, old: np.ndarray) -> float:
    """Largest change between two sets of phasors, relative to the larger of the two."""
    # four elements, several times a tick: plain floats are five times faster here
    a, b = new.tolist(), old.tolist()
    scale = max(max(map(abs, a)), max(map(abs, b)), 1e-12)
    return max(abs(x - y) for x, y in zip(a, b, strict=True)) / scale


class Fidelity(enum.Enum):
    """Which power-chain model the engine runs."""

    ENVELOPE = "envelope"
    SWITCH = "switch"


class Engine:
    """Firmware + power chain + plant + bench, advanced one control period at a time.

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
        self.thermal = ThermalNetwork(params.thermal, self.scenario.initial_temp_c
                                      if self.scenario.initial_temp_c is not None
                                      else params.bench.ambient_temp_c)
        self._temps_applied = self.thermal.temps.copy()
        #: losses summed since the thermal network last stepped, J, over that time, s
        self._heat_j, self._heat_s = (0.0, 0.0), 0.0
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
        self.firmware = Firmware(self, poller, params.firmware)
        self._clk_hz = params.power.pwm.clock_hz
        self._dead = dead_counts_for(params.power.pwm.dead_time_s, self._clk_hz)
        self._c0 = (self.motor.stator.c0, self.motor.stator.c0, self.motor.rotor.c0,
                    self.motor.rotor.c0)
        #: called with the engine after every control period (telemetry, tests)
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
        self._switch = (SwitchStage(self.params, self.motor)
                        if self.fidelity is Fidelity.SWITCH else None)
        self.time_s = 0.0
        self.ticks = 0
        self._drive = Drive(2 * np.pi * 47500.0, 0j, 0j, 0j, 0j, 0.0)
        self._drive_settled = np.ones(4, bool)
        self._chain_readings: ChainReadings = IDLE
        self._outputs: Outputs | None = None
        self._registers_held = False
        self._ramp_started = False
        self._speed_rate = 1.0
        self._bench_readings = BenchReadings(
            stator_temp_c=float(self.thermal.temps[0]),
            rotor_temp_c=float(self.thermal.temps[1]),
        )
        self._ff_key: tuple | None = None
        self._ff_amplitude = 0.0
        self._ff_motional = np.zeros(4, complex)
        self._registers: PwmRegisters | None = None
        self._last_amplitude = 0.0
        self._anchor: tuple[FeedForward, float] | None = None
        #: target phasors of the last full feed-forward, V, and the widths (counts) it chose
        self._ff_targets = np.zeros(4, complex)
        self._ff_widths: tuple[int, ...] = (0, 0, 0, 0)
        #: simulated time at which the registers last changed, s
        self._registers_since = 0.0
        #: the feed-forward was redone on the settled drive and kept the registers
        self._redo_spent = False
        #: the last full feed-forward was for a new request (not a change of the load)
        self._new_request = False
        #: the firmware's settings and _drive_key() as the last tick ran
        self._last_settings: object = None
        self._last_drive_key: tuple = ()
        #: the registers the amplitude loop last trimmed to
        self._trimmed: PwmRegisters | None = None
        #: the firmware's motional-current estimate once the drive had settled on the
        #: present registers, A (None until it has)
        self._settled_motional: np.ndarray | None = None
        #: what one count of width did to each group's voltage, in counts of the ideal
        #: bridge's law (learned by the amplitude loop), and the loop's last correction
        #: per channel (|V| before it, V; counts it moved) to learn it from
        self._loop_effect = np.ones(4)
        self._loop_probe: list[tuple[float, int] | None] = [None] * 4
        #: registers the loop last found in band, and per group (channel, target V,
        #: lowest and highest |V / target| that needs nothing)
        self._loop_bands: tuple[PwmRegisters, list[tuple[int, complex, float, float]]] | None
        self._loop_bands = None
        #: the last registers a ramp step scaled from the anchor
        self._scaled: PwmRegisters | None = None
        #: the anchor's bus voltage (V) and the motional admittance it expected (S), and
        #: the dead-time offsets (counts) the last ramp step found
        self._anchor_bus = 0.0
        self._anchor_admittance = np.zeros(4, complex)
        self._ramp_offsets: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0)
        #: per group: its current detection reads it open; the motional-current estimate
        #: (A) and the sensed voltages (V) last seen with every group connected
        self._open_groups = np.zeros(4, bool)
        self._connected: tuple[np.ndarray, tuple[complex, ...]] = (
            np.zeros(4, complex), (0j, 0j, 0j, 0j))
        self._solved_registers: PwmRegisters | None = None
        self._solved_bus = -1.0
        self._solved_motional = np.zeros(4, complex)
        self._v_open = np.zeros(4, complex)
        self._solved_supply = (0.0, 0.0)
        self._z_out = np.zeros(4, complex)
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
            periods = min(remaining, self._quiet_periods())
            self.tick(periods)
            remaining -= periods

    def _quiet_periods(self) -> int:
        """How many control periods the next tick may span without changing the result.

        While nothing the firmware does depends on time — the ramp at its end, no mode
        change pending, the feed-forward settled — and the motor ran steadily through the
        last tick, a tick of several periods gives what the periods one by one would:
        the plant integrates with its own adaptive steps, the sensors convert over the
        whole span, the last conversion is what a poll reads, and the stall watch adds
        the span up. Only the virtual clock uses it; anything moving falls back to
        single periods.
        """
        limit = self._periods_to_breakpoint()
        if (self.firmware.settings is not self._last_settings
                and self._drive_key() != self._last_drive_key):
            # A command changed what the bridges make (FREQ, VOLT, PHAS, SYST:POW): the
            # chain's response is taken once per tick, so a long first tick would run
            # it on the motor's load at the old setting (after a 23 Hz step, 3 % off
            # for the 54 ms the tick lasted).
            return 1
        if self.firmware.only_ramping() and self._ramp_started:
            # The ramp is linear and the plant's voltages are interpolated linearly
            # across a tick, so a few periods per tick trace the same ramp.
            return min(RAMP_PERIODS, limit)
        if not (self._registers_held and self.firmware.quiescent()):
            return 1
        if self._settled_motional is None and self._new_request:
            # After a new setting the feed-forward could only estimate the load the
            # motor settles to: the loop's first look at the settled drive is due, no
            # later. (After a trim or a change of load it is close already.)
            unsettled = self._registers_since + LOOP_SETTLE_S - self.time_s
            limit = min(limit, max(1, math.ceil(unsettled / self.dt - 1e-9)))
        # Grow the tick as the motor settles: at most QUIET_CHANGE of relative speed
        # change per tick, judged by the last tick's rate of change.
        rate = self._speed_rate
        quiet = MACRO_PERIODS if rate <= 0.0 else int(QUIET_CHANGE / rate)
        return max(1, min(MACRO_PERIODS, quiet, limit))

    def _drive_key(self) -> tuple:
        """The settings that decide the registers: period count, phase, amplitude, supply."""
        s = self.firmware.settings
        return (period_counts_for(s.frequency_hz, self._clk_hz), s.phase_deg, s.voltage_vpp,
                s.supply_on)

    def _periods_to_breakpoint(self) -> int:
        """Periods until the scenario's next breakpoint (a tick must not step over one)."""
        nxt = math.inf
        for profile in (self.scenario.load, self.scenario.ambient):
            if profile is not None:
                k = bisect.bisect_right(profile.times, self.time_s + 1e-12)
                if k < len(profile.times):
                    nxt = min(nxt, profile.times[k])
        if nxt == math.inf:
            return MACRO_PERIODS
        return max(1, int((nxt - self.time_s) / self.dt + 1e-9))

    def overruns(self) -> int:
        return self.clock.overruns if self.clock is not None else 0

    def reset(self) -> None:
        self._reset_state()

    def produced_frequency(self, frequency_hz: float) -> float:
        return produced_frequency(period_counts_for(frequency_hz, self._clk_hz), self._clk_hz)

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

    def _registers_for(self, request: BridgeRequest, period_counts: int, bus_v: float,
                       motional_estimate: np.ndarray) -> PwmRegisters:
        if request.amplitude_vpp <= 0.0 or bus_v <= 0.0:
            # Output off: the PWM stops with both low sides on. Zero-width pulses that
            # kept switching would still drive the groups through the dead-time diodes
            # (about 10 Vpp here).
            self._ff_key = None
            idle = channel_settings(request.mode, request.direction, 0, request.phase_deg,
                                    period_counts, dead_counts=self._dead)
            return dataclasses.replace(idle, channels=tuple(
                dataclasses.replace(c, enabled=False) for c in idle.channels))
        key = (request.mode, request.direction, request.phase_deg, period_counts, bus_v)
        # The FPGA's feed-forward inverts the network for the amplitude and the motional
        # current it expects. It is redone when the request changes, when the amplitude
        # has moved by AMPLITUDE_TOL (a ramp advances in such steps), and when the load
        # has moved (see _steady); between, the amplitude loop trims the widths. The
        # pulse width is an integer count: chasing every tick's estimate would only
        # toggle it between neighbours.
        ramping = request.amplitude_vpp != self._last_amplitude
        self._last_amplitude = request.amplitude_vpp
        steady = False  # the feed-forward below is redone on the settled drive
        if key == self._ff_key and self._registers is not None:
            scaled = self._registers is self._scaled
            close = (abs(request.amplitude_vpp - self._ff_amplitude)
                     <= AMPLITUDE_TOL * request.amplitude_vpp)
            if close and not (ramping or scaled):
                held = self._steady(request, period_counts, motional_estimate)
                if held is not None:
                    return held
                steady = True
            elif (close and not (scaled and not ramping)
                    and _moved(motional_estimate, self._ff_motional) <= MOTIONAL_TOL):
                return self._registers
            elif (ramping and self._anchor is not None
                    and RAMP_WINDOW[0] <= request.amplitude_vpp / self._anchor[1]
                    <= RAMP_WINDOW[1]
                    # the motor's load as the anchor saw it, scaled with the ramp: after a
                    # frequency change it moves (its modes settle to the new detuning),
                    # and scaled registers overshot the ramp by a quarter (191 V, seen)
                    and _moved(motional_estimate, self._ff_motional * request.amplitude_vpp
                               / self._anchor[1]) <= RAMP_MOTIONAL_TOL
                    and self._on_ramp()):
                return self._ramp_registers(request)
        targets = target_phasors(request.mode, request.direction, 0.5 * request.amplitude_vpp,
                                 request.phase_deg)
        # The motional current to expect at the target is the motor's admittance as
        # measured (current over voltage last period) times the target voltage; while
        # ramping, last period's current belongs to a smaller voltage.
        volts = np.array(self._chain_readings.piezo_voltages, complex)
        known = np.abs(volts) > 1.0
        admittance = motional_estimate / np.where(known, volts, 1.0)
        omega, omega_seen = self.chain.omega(period_counts), self._drive.omega
        if omega != omega_seen:
            # A frequency step: the admittance was measured at the old frequency. The
            # step moves the motional branch's reactance (by the datasheet L1 and C1,
            # whose difference hardly depends on where the resonance has drifted); its
            # loss, the contact's included, stays. Taken as it was, the feed-forward
            # missed by 3.5 % after a 23 Hz step on the flank under 0.2 N*m.
            for k, net in enumerate(self.chain.networks):
                if known[k] and admittance[k] != 0:
                    shift = net.motional_impedance(omega) - net.motional_impedance(omega_seen)
                    admittance[k] = 1.0 / (1.0 / admittance[k] + shift)
        # A group with no voltage to measure by (power-on, a tiny amplitude) is expected
        # to draw what its datasheet motional branch would: taken as unloaded, the first
        # pulses of a soft start came out a fifth of the target or a fifth over it.
        prior = np.array([t / net.motional_impedance(omega)
                          for t, net in zip(targets.tolist(), self.chain.networks, strict=True)])
        expected = np.where(known, admittance * targets, prior)
        ff = self.chain.feed_forward(request.mode, request.direction, targets,
                                     expected, request.phase_deg, period_counts, bus_v)
        if steady:
            # redone for the load as it now is: the baseline a further move is judged by
            self._settled_motional = motional_estimate.copy()
            if ff.registers == self._registers:
                # It chose what runs already (a group it cannot bring to its target, an
                # open one): keep the registers, and do not redo it on this state again.
                ff = dataclasses.replace(ff, registers=self._registers)
                self._redo_spent = True
        self._new_request = key != self._ff_key
        self._ff_key = key
        self._ff_amplitude = request.amplitude_vpp
        self._ff_motional = motional_estimate.copy()
        self._ff_targets = targets
        self._ff_widths = ff.width_counts
        self._loop_probe = [None] * 4  # the feed-forward moved the widths itself
        self._registers = ff.registers
        self._anchor = (ff, request.amplitude_vpp)
        self._anchor_bus = bus_v
        self._anchor_admittance = np.divide(expected, targets, out=np.zeros(4, complex),
                                            where=targets != 0)
        self._ramp_offsets = ff.offset_counts
        self._scaled = None
        return ff.registers

    def _steady(self, request: BridgeRequest, period_counts: int,
                motional_estimate: np.ndarray) -> PwmRegisters | None:
        """Registers for a steady request, or None where a full feed-forward is due.

        After any change of the registers the drive is left to settle for
        LOOP_SETTLE_S (several envelope time constants of the modes). The motional
        current it then settles to is the baseline: a move of MOTIONAL_TOL from it is a
        change of the load, and the feed-forward is redone. In between, the amplitude
        loop holds the voltage. A feed-forward redone on a current still settling from
        the last change chased its own transient: near resonance, where the pulse width
        moves the voltage up to three times what the bridge's law says, one such
        feed-forward missed by 2 % and the next ones, a period apart, toggled 6 V
        around the target for seconds.
        """
        held = self._registers
        assert held is not None
        if self.time_s - self._registers_since < LOOP_SETTLE_S - 1e-9:
            return held
        if self._settled_motional is None:
            self._settled_motional = motional_estimate.copy()
        registers: PwmRegisters | None = None
        if _moved(motional_estimate, self._settled_motional) <= MOTIONAL_TOL:
            registers = self._amplitude_loop(request, period_counts)
        return registers

    def _amplitude_loop(self, request: BridgeRequest,
                        period_counts: int) -> PwmRegisters | None:
        """Registers held, or trimmed toward the target by the sensed piezo voltages.

        Between full feed-forwards the motor's load drifts (a warming stator detunes),
        and the piezo voltage with it: up to about 1 % before the feed-forward was
        redone, then a jump back. Like a drive's amplitude control, this loop compares
        each group's settled voltage with its target and moves the pulse width by the
        counts the amplitude still misses.

        What one count does is the ideal bridge's law (the fundamental follows
        ``sin(π w / N)``) until the loop has seen it: the voltage does not follow the
        law in proportion, because the motor's motional current is not linear in its
        voltage and the dead-time diodes' share moves with the width (one count moved
        the voltage 1.6 times what the law says under 0.3 N·m, and a loop trusting the
        law toggled between two widths). So the effect of its own last correction is
        what it uses. It acts only when the amplitude is off by more than
        LOOP_HYSTERESIS_COUNTS of the law and more than half of what one count does: a
        corrected width then does not toggle with its neighbour, the registers stay
        held and quiet stretches long. It stays within LOOP_AUTHORITY of the
        feed-forward and leaves narrow pulses alone (there the law fails; the
        feed-forward searches them). New registers get a full chain solve, as any do.

        Parameters
        ----------
        request : BridgeRequest
            The steady request the last full feed-forward was made for.
        period_counts : int
            Period counter N.

        Returns
        -------
        PwmRegisters or None
            The registers held (the same object) or the trimmed ones; None where a
            full feed-forward is due instead: a group's phase is LOOP_PHASE_DEG off its
            target (the pulse centres are the feed-forward's to set) or its amplitude
            LOOP_REDO off (the feed-forward missed by more than a trim).
        """
        old = self._registers
        assert old is not None and self._anchor is not None
        volts = self._chain_readings.piezo_voltages
        bands = self._loop_bands
        if bands is not None and bands[0] is old:
            # the usual case: every group inside its band, nothing to do
            for k, target, lo, hi in bands[1]:
                ratio = volts[k] / target
                size = abs(ratio)
                if not (lo <= size <= hi and abs(ratio.imag) <= size * LOOP_PHASE_SIN
                        and ratio.real > 0.0):
                    break
            else:
                return old
        n = period_counts
        narrow = NARROW_FRACTION * n
        widths = [ch.width_counts(n) for ch in old.channels]
        changed = False
        inside = []
        for k, target in enumerate(self._ff_targets.tolist()):
            w, w_ff = widths[k], self._ff_widths[k]
            v = complex(volts[k])
            probe, self._loop_probe[k] = self._loop_probe[k], None
            if target == 0 or self._open_groups[k]:
                continue  # nothing to hold, or an open lead's voltage to chase
            ratio = v / target
            if abs(cmath.phase(ratio)) > LOOP_PHASE_RAD or abs(abs(ratio) - 1.0) > LOOP_REDO:
                # The phase drifted (the feed-forward sets the pulse centres), or the
                # feed-forward missed by more than a trim (at power-on it expected the
                # datasheet motional branch, without the contact; after a frequency step,
                # less than the motor draws).
                # On the settled drive it is redone with the load as it now is, once.
                if not self._redo_spent:
                    return None
                continue
            if min(w, w_ff) < narrow or w >= n // 2:
                inside.append((k, target, 1.0 - LOOP_REDO, 1.0 + LOOP_REDO))
                continue
            amplitude = abs(target)
            law = math.pi / n / math.tan(math.pi * w / n)  # relative change per count
            if probe is not None:
                v_before, counts = probe
                seen = (abs(v) - v_before) / amplitude / counts / law
                if LOOP_GAIN_RANGE[0] <= seen <= LOOP_GAIN_RANGE[1]:
                    self._loop_effect[k] = seen
            per_count = self._loop_effect[k] * law
            band = max(LOOP_HYSTERESIS_COUNTS * law, 0.55 * per_count)  # relative
            missing = (amplitude - abs(v)) / amplitude  # relative
            s_ff = math.sin(math.pi * w_ff / n)
            lo = math.ceil(n / math.pi * math.asin(s_ff * (1.0 - LOOP_AUTHORITY)))
            hi = math.floor(n / math.pi * math.asin(min(1.0, s_ff * (1.0 + LOOP_AUTHORITY))))
            wanted = max(math.ceil(narrow), w + round(missing / per_count))
            w_new = min(hi, max(lo, wanted))
            if abs(missing) > band and w_new != w:
                self._loop_probe[k] = (abs(v), w_new - w)
                widths[k] = int(w_new)
                changed = True
            elif abs(missing) > band and wanted != w and not self._redo_spent:
                return None  # at the end of its authority: a fresh feed-forward
            else:
                inside.append((k, target, 1.0 - band, 1.0 + band))
        if not changed:
            self._loop_bands = (old, inside)
            return old
        # The pulse centres stay the feed-forward's: each trim rounds its edges from the
        # same centres (taken back from the rounded counts, a width changed by an odd
        # count moved the centre by half a count either way, trim after trim).
        ff, amplitude = self._anchor
        registers = channel_settings(request.mode, request.direction, widths,
                                     request.phase_deg, n, dead_counts=self._dead,
                                     trim_counts=ff.trim_counts)
        self._registers = registers
        self._trimmed = registers
        # a soft stop from here scales these widths, not the feed-forward's
        self._anchor = (dataclasses.replace(ff, registers=registers, width_counts=tuple(widths)),
                        amplitude)
        return registers

    def _on_ramp(self) -> bool:
        """Every driven group's sensed voltage is where the last registers aimed it."""
        amplitude = 0.5 * self._ff_amplitude
        tol = max(RAMP_TRACK_TOL * amplitude, RAMP_TRACK_FLOOR_V)
        volts = self._chain_readings.piezo_voltages
        for k, target in enumerate(self._ff_targets.tolist()):
            if target == 0 or self._open_groups[k]:
                continue
            v = complex(volts[k])
            if abs(abs(v) - amplitude) > tol or abs(cmath.phase(v / target)) > RAMP_TRACK_RAD:
                return False
        return True

    def _ramp_registers(self, request: BridgeRequest) -> PwmRegisters:
        """Registers for a ramp step, scaled from the last full feed-forward (the anchor).

        During a soft start or stop the amplitude moves every period; the anchor's
        registers are scaled to it (:meth:`EnvelopeChain.scale_feed_forward`: the bridge
        fundamental in proportion, what the dead-time diodes add found at the new
        width). Scaling the bare widths by the ideal bridge's law overshot the ramp by up
        to 20 % on the narrow rotor pulses, whose diodes take some 11 of 100 counts. A
        full feed-forward re-anchors the ramp once the amplitude has left RAMP_WINDOW of
        the anchor's, and once more when the ramp ends.
        """
        assert self._anchor is not None
        ff, amplitude = self._anchor
        scaled = self.chain.scale_feed_forward(
            ff, request.amplitude_vpp / amplitude, request.mode, request.direction,
            request.phase_deg, self._anchor_bus, self._anchor_admittance, self._ramp_offsets)
        self._ramp_offsets = scaled.offset_counts
        self._registers = scaled.registers
        self._ff_amplitude = request.amplitude_vpp
        self._scaled = scaled.registers
        return scaled.registers

    def _piezo(self, registers: PwmRegisters, bus_v: float, omega: float,
               motional: np.ndarray, admittance: np.ndarray) -> tuple[np.ndarray,
                                                                     tuple[float, float]]:
        """Piezo voltage phasors and supply currents for the plant's present load.

        The network is linear in the motional current: ``V = V_oc − Z_out I_m``. Taking
        ``I_m`` from the previous period makes an explicit loop that rings; instead the
        load is taken as the motional admittance ``Y`` the plant showed last period,
        ``V = V_oc / (1 + Z_out Y)``. ``V_oc`` comes from a full solve of the chain
        (bridge pattern, dead-time diodes, network), redone when the registers or the
        bus change (every step of a ramp too: scaling the anchor's ``V_oc`` with the
        ideal bridge's law hid what the dead-time diodes do to narrow pulses), or when
        the motional currents have moved by SOLVE_TOL (the linear update is exact but for
        the dead-time diodes, which follow the current).
        """
        if not (registers is self._solved_registers and bus_v == self._solved_bus
                and _moved(motional, self._solved_motional) <= SOLVE_TOL):
            self._full_solve(registers, bus_v, omega, motional, admittance)
        return self._v_open / (1.0 + self._z_out * admittance), self._solved_supply

    def _load_admittance(self, motional: np.ndarray, volts: np.ndarray, omega: float,
                         connected: np.ndarray) -> np.ndarray:
        """The motional admittance (S) each group loads the chain with this period.

        The motional admittance the plant showed at the end of the last period. Where
        that cannot be read off (an undriven group) or is still settling (a voltage that
        jumped last period: the plant ramps it across the period, and its mode lags by
        its envelope time constant, 0.2-0.3 ms), the mode settles within a fraction of
        this period: its steady admittance, the contact's damping included, is the load.
        (Taken as none at power-on, the first pulses of a soft start gave five times what
        the switch-exact chain gives; taken as measured after a hard start, 195 V where
        150 V was asked.)
        """
        reliable = (np.abs(volts) > 1e-9) & self._drive_settled
        if reliable.all():
            return motional / volts
        assert self._outputs is not None
        modal = self._modal_admittance(omega, self._outputs.contact_damping) * connected
        return np.divide(motional, volts, out=modal, where=reliable)

    def _modal_admittance(self, omega: float, contact: tuple[float, float]) -> np.ndarray:
        """Each group's motional admittance with its mode settled, S, under the contact's
        extra damping of the stator's and the rotor's modes (N·s/m)."""
        stator = self.motor.stator.motional_admittance(omega, contact[0])
        rotor = self.motor.rotor.motional_admittance(omega, contact[1])
        return np.array([stator, stator, rotor, rotor])

    def _full_solve(self, registers: PwmRegisters, bus_v: float, omega: float,
                    motional: np.ndarray, admittance: np.ndarray) -> None:
        # The hardware is the firmware's model of it unless a fault changed it (an open
        # piezo group); the feed-forward keeps using the model. The diodes are decided on
        # the current the motor draws at the new voltage (its admittance), not on last
        # period's current: they make most of a narrow pulse's fundamental.
        chain = self.faults.hardware_chain(self.chain)
        state = chain.solve_admittance(registers, bus_v, admittance)
        self._z_out = np.array([net.thevenin(omega, chain.loop_resistance)[1]
                                for net in chain.networks])
        self._solved_registers = registers
        self._solved_bus = bus_v
        self._solved_motional = motional.copy()
        v = np.asarray(state.v_piezo, complex)
        self._v_open = v * (1.0 + self._z_out * admittance)
        self._solved_supply = state.vibrator_bus_current

    def tick(self, periods: int = 1) -> None:
        """One control tick of ``periods`` control periods (1 but in quiet stretches)."""
        for hook in self.before_tick:
            hook(self)
        dt = self.dt * periods
        w_before = float(self.motor.x[8])
        ff_before = self._registers
        request = self.firmware.control(dt, self._chain_readings, self._bench_readings)
        # The brake follows the host's set point plus the scenario's disturbance, at the
        # end of the tick (the plant interpolates it across the tick).
        end_s = self.time_s + dt
        self.bench.brake_nm = (self.firmware.settings.load_torque_nm + self.scenario.load(end_s)
                               + self.faults.holding_torque_nm())
        if self.scenario.ambient is not None:
            self.bench.ambient_c = self.scenario.ambient(end_s)
        n = period_counts_for(request.frequency_hz, self._clk_hz)
        omega = self.chain.omega(n)
        bus_v = (self.faults.bus_voltage(self.params.power.bridge.bus_voltage_v)
                 if request.supply_on else 0.0)
        # The firmware estimates the motional current from what its current detection
        # measured last period: group current less the clamped capacitance's share.
        cr = self._chain_readings
        estimate = np.array([i - 1j * omega * c0 * v for i, v, c0 in
                             zip(cr.group_currents, cr.piezo_voltages, self._c0, strict=True)])
        # A group that reads open tells nothing of the load it will have when its lead
        # is back: the feed-forward keeps expecting the motional admittance last seen
        # connected (the estimate taken as read, -jωC0·V, widened the pulses to push the
        # unloaded network to the target, and the reconnected group saw 520 V and
        # tripped). Admittance, not current: the sensed voltage of an open lead differs.
        reading_open = self.firmware.groups_reading_open()
        self._open_groups = np.array(reading_open)
        if any(reading_open):
            est, v = self._connected
            volts = np.array(cr.piezo_voltages, complex)
            admittance = np.divide(est, v, out=np.zeros(4, complex), where=np.abs(v) > 1.0)
            estimate = np.where(self._open_groups & (np.abs(volts) > 1.0),
                                admittance * volts, estimate)
        else:  # kept as read; divided only when a group reads open
            self._connected = (estimate, cr.piezo_voltages)
        registers = self._registers_for(request, n, bus_v, estimate)
        if registers is not ff_before:
            self._registers_since = self.time_s
            self._settled_motional = None
            self._redo_spent = False
        # The plant's outputs at the end of the last period are its state now.
        if self._outputs is None:
            self._outputs = self.motor.outputs(self._drive)
        connected = self.faults.connected()  # 0 for an open piezo group
        volts = np.array(self._drive[1:5], complex)
        if self._switch is not None:
            drive, supply = self._switch.advance(self.time_s + dt, registers, bus_v, omega,
                                                 self.bench.brake_nm)
            sensed = np.array(drive[1:5], complex)
        else:
            motional = np.array(self._outputs.motional_currents) * connected
            admittance = self._load_admittance(motional, volts, omega, connected)
            v_piezo, supply = self._piezo(registers, bus_v, omega, motional, admittance)
            sensed = v_piezo  # the board's voltage sense sits before any open connection
            v_piezo = v_piezo * connected
            drive = Drive(omega, complex(v_piezo[0]), complex(v_piezo[1]),
                          complex(v_piezo[2]), complex(v_piezo[3]), self.bench.brake_nm)
            start = self._drive._replace(omega=omega, load_torque=drive.load_torque)
            self.motor.advance(dt, start, drive)
        # a group whose voltage moved by more than SETTLED_STEP per period in this tick
        # has a mode still settling at its end (its lag is a fixed 0.2-0.3 ms: over a
        # tick of several periods the same move leaves it as settled as a slow ramp)
        before, after = np.abs(volts), np.abs(np.array(drive[1:5], complex))
        self._drive_settled = (np.abs(after - before)
                               <= SETTLED_STEP * periods * np.maximum(after, before))
        self._drive = drive
        out = self.motor.outputs(drive)
        self._outputs = out
        supply = self.faults.supply_currents(supply, registers, bus_v, request.amplitude_vpp)
        for sensor, current in zip(self.sensors, supply, strict=True):
            sensor.feed(dt, current, bus_v)
        # An open group's lead carries no current, whatever its mode does.
        group = np.array(out.group_currents) * connected
        self._chain_readings = ChainReadings(
            piezo_voltages=tuple(complex(v) for v in sensed),  # type: ignore[arg-type]
            group_currents=tuple(complex(i) for i in group),  # type: ignore[arg-type]
            supply_currents=supply,
            bus_voltage_v=bus_v,
        )
        self._heat(dt, drive, out)
        self._bench_readings = self.bench.read(out, self.thermal.temps)
        self.firmware.observe(self._chain_readings, self._bench_readings)
        self.ticks += periods
        # Time as a whole number of periods, so it does not drift by rounding.
        self.time_s = self.ticks * self.dt
        w_after = float(self.motor.x[8])
        # A trim by the amplitude loop moves the voltage by about a count (0.3 %). The
        # plant integrated the motor's answer inside this tick, and the chain's response,
        # taken with the motor's admittance at the tick's start, holds for it (that
        # admittance hardly moves with 0.3 % of voltage): the next ticks keep the length
        # the drift before allowed. Judged by the step it made, about five single-period
        # ticks followed each trim, a fifth of the engine's time with a warming motor.
        trimmed = self._registers is self._trimmed and self._registers is not ff_before
        self._registers_held = self._registers is ff_before or trimmed
        self._ramp_started = self.firmware.only_ramping()
        if not trimmed:
            self._speed_rate = abs(w_after - w_before) / (abs(w_after) + 1.0) / periods
        if self.firmware.settings is not self._last_settings:  # a command wrote them
            self._last_settings = self.firmware.settings
            self._last_drive_key = self._drive_key()
        for observer in self.observers:
            observer(self)

    def _heat(self, dt: float, drive: Drive, out: Outputs) -> None:
        """Losses heat the vibrators; their resonance and damping follow the temperature.

        The losses are summed tick by tick and the thermal network (time constants of
        minutes) is stepped with their mean every THERMAL_STEP_S: the energy is the
        same, and stepping it every control period cost 4 % of the engine's time.
        """
        stator_w, rotor_w = heat_sources(self.motor, drive, out, self.params.thermal)
        self._heat_j = (self._heat_j[0] + stator_w * dt, self._heat_j[1] + rotor_w * dt)
        self._heat_s += dt
        if self._heat_s < THERMAL_STEP_S - 1e-12:
            return
        h = self._heat_s
        self.thermal.step(h, (self._heat_j[0] / h, self._heat_j[1] / h), self.bench.ambient_c)
        self._heat_j, self._heat_s = (0.0, 0.0), 0.0
        if np.max(np.abs(self.thermal.temps - self._temps_applied)) >= TEMP_STEP_K:
            self.retune()

    def retune(self) -> None:
        """Re-derive the vibrators' resonance and damping from the temperature.

        A resonance fault (``usmdrive.faults``) shifts the parameters first, so it goes
        the way the thermal drift goes.
        """
        temps = self.thermal.temps
        self._temps_applied = temps.copy()
        ref = REFERENCE_TEMP_C
        plant = self.params.plant
        cp = plant.contact
        stator, rotor = self.faults.tuned(plant.stator, plant.rotor)
        self.motor.stator = Vibrator(drifted(stator, temps[0] - ref, self.params.thermal),
                                     cp.wave_number, cp.radius_m)
        self.motor.rotor = Vibrator(drifted(rotor, temps[1] - ref, self.params.thermal),
                                    cp.wave_number, cp.radius_m)

    def hardware_changed(self) -> None:
        """A fault changed the hardware: the next tick solves the chain and the
        feed-forward afresh and runs a single control period."""
        self._ff_key = None
        self._anchor = None
        self._scaled = None
        self._solved_registers = None
        self._registers_held = False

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
        return (b.speed_rpm, b.torque_nm, b.power_w, cur[0], cur[1],
                self.produced_frequency(self.firmware.settings.frequency_hz), vpp)
