"""Switch-exact fidelity in the engine: the modes live in the power chain's circuit.

In the switch-exact chain the motional branch of each piezo group (R1, L1, C1) *is* the
bending mode, integrated exactly edge to edge with the bridges and the network. The
plant then only adds what the circuit does not know: the contact and the rotor. Each
control period the stage advances the chain by whole PWM periods, reads the modes back
from the demodulated motional currents (``Q = I_m / (jωΘ)``), lets the plant step its
rotor on them, and hands the contact's damping back to the circuit as extra motional
resistance ``R_c = c_contact / Θ²`` (the circuit's maps are rebuilt only when that moves
by RESISTANCE_TOL, so the cached matrix exponentials stay in use while it runs
steadily). When the engine retunes the vibrators (temperature, an injected resonance
fault) the motional branches are re-derived from them.
"""

from __future__ import annotations

import math

from usmdrive.params import Params
from usmdrive.plant import Drive, Motor
from usmdrive.power.envelope import EnvelopeChain
from usmdrive.power.pwm import PwmRegisters, period_counts_for, produced_frequency
from usmdrive.power.scope import ScopeResult, ScopeSettings, check_recording
from usmdrive.power.switch_exact import SwitchChain

#: relative change of a channel's motional resistance that rebuilds its circuit maps:
#: well below what the contact adds to R1 (a few %), or its damping is never applied
RESISTANCE_TOL = 1e-3


class SwitchStage:
    """The switch-exact chain coupled to the plant's contact and rotor.

    Parameters
    ----------
    params : Params
        The parameter set.
    motor : Motor
        The plant whose rotor and contact are used (its modes are overwritten).
    """

    def __init__(self, params: Params, motor: Motor) -> None:
        self.params = params
        self.motor = motor
        self._extra = [0.0, 0.0, 0.0, 0.0]
        # from the motor's vibrators as they are, not the parameter set's: an engine
        # reset keeps a retuned motor (its temperature, a resonance fault)
        self._derive_branches()
        self.chain = SwitchChain(params, loads=self._loads)
        self._written: PwmRegisters | None = None

    def _derive_branches(self) -> None:
        """The four motional branches (BVD loads) and force factors of the motor's
        present vibrators."""
        stator, rotor = self.motor.stator, self.motor.rotor
        #: the vibrators the motional branches were derived from
        self._vibrators = (stator, rotor)
        s, r = stator.params.bvd(), rotor.params.bvd()
        self._loads = [tuple(s), tuple(s), tuple(r), tuple(r)]
        self._theta = (stator.theta, stator.theta, rotor.theta, rotor.theta)

    def _retune(self) -> None:
        """Re-derive the motional branches and hand them (contact included) to the chain."""
        self._derive_branches()
        for k, (c0, r1, l1, c1) in enumerate(self._loads):
            self.chain.set_load(k, (c0, r1 + self._extra[k], l1, c1))

    def advance(
        self,
        until_s: float,
        registers: PwmRegisters,
        bus_v: float,
        omega: float,
        load_torque: float,
    ) -> tuple[Drive, tuple[float, float]]:
        """Run the chain up to ``until_s`` (whole periods) and the rotor with it.

        ``bus_v`` is the bridges' supply, V (0 with the hard switch open). Returns the
        drive (piezo voltage phasors of the last period) and the mean supply current of
        the stator's and the rotor's bridges over the interval.
        """
        chain = self.chain
        stator, rotor = self._vibrators
        if self.motor.stator is not stator or self.motor.rotor is not rotor:
            self._retune()
        if registers is not self._written:
            chain.write(registers)
            self._written = registers
        # the bus as the engine has it: 0 with the hard switch open, less under a sag (the
        # channels' maps are keyed by it, so a new voltage rebuilds them)
        chain.bus_on = bus_v > 0.0
        chain.supply_v = bus_v if bus_v > 0.0 else chain.supply_v
        period = registers.period_counts / self.params.power.pwm.clock_hz
        n = max(1, round((until_s - chain.time_s) / period))
        h = n * period
        rec = chain.advance(n)
        v = rec.v_piezo[-1]
        i_m = rec.i_motional[-1]
        q = [complex(i_m[k] / (1j * omega * self._theta[k])) for k in range(4)]
        x = self.motor.x
        for k in range(4):
            x[2 * k], x[2 * k + 1] = q[k].real, q[k].imag
        drive = Drive(
            omega, complex(v[0]), complex(v[1]), complex(v[2]), complex(v[3]), load_torque
        )
        c_s, c_r = self.motor.step_rotor(h, drive)
        for k, c in enumerate((c_s, c_s, c_r, c_r)):
            extra = max(c, 0.0) / self._theta[k] ** 2
            c0, r1, l1, c1 = self._loads[k]
            if abs(extra - self._extra[k]) > RESISTANCE_TOL * (r1 + self._extra[k]):
                self._extra[k] = extra
                chain.set_load(k, (c0, r1 + extra, l1, c1))
        bus = rec.bus_current.mean(axis=0)
        return drive, (float(bus[:2].sum()), float(bus[2:].sum()))


def scope_with_plant(
    params: Params, settings: ScopeSettings, torque_nm: float
) -> tuple[ScopeResult, float]:
    """``usmdrive scope`` with the motor attached: switch-exact chain, contact and rotor.

    Drives from rest at the setting (feed-forward registers, hard start) with the
    dynamometer braking at ``torque_nm`` for ``settings.settle_s``, then records the
    window. Returns the waveforms and the rotor speed at the end of the settling, rpm.
    """
    pwm = params.power.pwm
    check_recording(settings, pwm.clock_hz)
    n = period_counts_for(settings.frequency_hz, pwm.clock_hz)
    bus = params.power.bridge.bus_voltage_v
    envelope = EnvelopeChain.from_params(params)
    ff = envelope.linear_feed_forward(
        settings.mode, settings.direction, settings.volt_pp / 2.0, settings.phase_deg, n, bus
    )
    motor = Motor(params.plant)
    stage = SwitchStage(params, motor)
    omega = envelope.omega(n)
    control = params.firmware.control_period_s
    while stage.chain.time_s + 0.5 * n / pwm.clock_hz < settings.settle_s:
        until = min(stage.chain.time_s + control, settings.settle_s)
        stage.advance(until, ff.registers, bus, omega, torque_nm)
    window = max(1, math.ceil(settings.window_s * pwm.clock_hz / n))
    waves = stage.chain.record(window, settings.stride_ticks)
    speed_rpm = float(motor.x[8]) * 60.0 / (2.0 * math.pi)
    return ScopeResult(waves, ff, produced_frequency(n, pwm.clock_hz)), speed_rpm
