"""Envelope fidelity in the engine: the phasor chain loaded by the plant, period by period.

The network is linear in the motional current: ``V = V_oc − Z_out I_m``. Taking ``I_m``
from the previous period makes an explicit loop that rings; instead the load is the
motional admittance ``Y`` the plant showed last period, ``V = V_oc / (1 + Z_out Y)``.
``V_oc`` comes from a full solve of the chain (bridge pattern, dead-time diodes,
network), redone when the registers or the bus change (every step of a ramp too: what
the dead-time diodes do to a narrow pulse does not scale), or when the motional
currents have moved by SOLVE_TOL (the linear update is exact but for the dead-time
diodes, which follow the current).
"""

from __future__ import annotations

import numpy as np

from usmdrive.plant import Drive, Motor, Outputs
from usmdrive.power.envelope import EnvelopeChain, largest_change
from usmdrive.power.pwm import PwmRegisters

#: relative change of the motional currents that redoes the full chain solve (its
#: dead-time diodes follow the current; a coarser tolerance shows as small jumps)
SOLVE_TOL = 3e-3
#: relative change of a group's voltage per control period past which its mode is taken
#: as still settling at the tick's end (a soft start moves 1-2 % a period; a hard start
#: or stop all of it in one)
SETTLED_STEP = 0.1


class EnvelopeStage:
    """The envelope chain coupled to the plant's modes, contact and rotor.

    Parameters
    ----------
    motor : Motor
        The plant the chain drives (advanced by :meth:`advance`).
    """

    def __init__(self, motor: Motor) -> None:
        self.motor = motor
        #: per group: its mode had settled at the end of the last tick
        self._settled = np.ones(4, bool)
        self._solved_registers: PwmRegisters | None = None
        self._solved_bus = -1.0
        self._solved_motional = np.zeros(4, complex)
        self._v_open = np.zeros(4, complex)
        self._solved_supply = (0.0, 0.0)
        self._z_out = np.zeros(4, complex)

    def invalidate(self) -> None:
        """The hardware changed: the next period solves the chain afresh."""
        self._solved_registers = None

    def advance(
        self,
        dt: float,
        periods: int,
        start: Drive,
        outputs: Outputs,
        registers: PwmRegisters,
        bus_v: float,
        omega: float,
        brake_nm: float,
        connected: np.ndarray,
        hardware: EnvelopeChain,
    ) -> tuple[Drive, tuple[float, float], np.ndarray]:
        """The piezo voltages for the plant's load, and the plant advanced with them.

        Parameters
        ----------
        dt : float
            Length of the tick, s (``periods`` control periods).
        start : Drive
            The drive the plant saw at the end of the last tick.
        outputs : Outputs
            The plant's outputs at that drive.
        registers, bus_v, omega
            PWM registers, bus voltage (V) and drive frequency (rad/s) of the tick.
        brake_nm : float
            The brake's torque at the tick's end, N·m.
        connected : ndarray, shape (4,)
            1 for a piezo group connected to its network, 0 for an open one.
        hardware : EnvelopeChain
            The chain that really drives the groups.

        Returns
        -------
        (drive, supply, sensed)
            The drive at the tick's end; the stator's and rotor's bridges' supply
            currents, A; the voltage phasors the board senses (before any open
            connection), V.
        """
        volts = np.array(start[1:5], complex)
        before = np.abs(volts)
        motional = np.array(outputs.motional_currents) * connected
        admittance = self._load_admittance(motional, volts, before, omega, connected, outputs)
        if not (
            registers is self._solved_registers
            and bus_v == self._solved_bus
            and largest_change(motional, self._solved_motional) <= SOLVE_TOL
        ):
            self._full_solve(hardware, registers, bus_v, omega, motional, admittance)
        sensed = self._v_open / (1.0 + self._z_out * admittance)
        v_piezo = sensed * connected
        va, vb, vap, vbp = v_piezo.tolist()
        drive = Drive(omega, va, vb, vap, vbp, brake_nm)
        # the tick's start at its frequency and brake (a NamedTuple's _replace is slow)
        begin = Drive(omega, start.va, start.vb, start.vap, start.vbp, brake_nm)
        self.motor.advance(dt, begin, drive)
        # A group whose voltage moved by more than SETTLED_STEP per period has a mode
        # still settling at the tick's end (its lag is a fixed 0.2-0.3 ms: over a tick
        # of several periods the same move leaves it as settled as a slow ramp).
        after = np.abs(v_piezo)
        self._settled = np.abs(after - before) <= SETTLED_STEP * periods * np.maximum(after, before)
        return drive, self._solved_supply, sensed

    def _load_admittance(
        self,
        motional: np.ndarray,
        volts: np.ndarray,
        magnitude: np.ndarray,
        omega: float,
        connected: np.ndarray,
        outputs: Outputs,
    ) -> np.ndarray:
        """The motional admittance (S) each group loads the chain with this period.

        The admittance the plant showed at the end of the last period. Where that cannot
        be read off (an undriven group) or is still settling (a voltage that jumped last
        period: the plant ramps it across the period, and its mode lags by its envelope
        time constant), the mode settles within a fraction of this period: its steady
        admittance, the contact's damping included, is the load.
        """
        reliable = (magnitude > 1e-9) & self._settled  # magnitude: |volts|, V
        if all(reliable.tolist()):  # four flags: cheaper than ndarray.all
            return motional / volts
        contact = outputs.contact_damping
        stator = self.motor.stator.motional_admittance(omega, contact[0])
        rotor = self.motor.rotor.motional_admittance(omega, contact[1])
        modal = np.array([stator, stator, rotor, rotor]) * connected
        return np.divide(motional, volts, out=modal, where=reliable)

    def _full_solve(
        self,
        chain: EnvelopeChain,
        registers: PwmRegisters,
        bus_v: float,
        omega: float,
        motional: np.ndarray,
        admittance: np.ndarray,
    ) -> None:
        # The diodes are decided on the current the motor draws at the new voltage (its
        # admittance), not on last period's current: they make most of a narrow
        # pulse's fundamental.
        state = chain.solve_admittance(registers, bus_v, admittance)
        self._z_out = chain.output_impedances(omega)
        self._solved_registers = registers
        self._solved_bus = bus_v
        self._solved_motional = motional.copy()
        v = np.asarray(state.v_piezo, complex)
        self._v_open = v * (1.0 + self._z_out * admittance)
        self._solved_supply = state.vibrator_bus_current
