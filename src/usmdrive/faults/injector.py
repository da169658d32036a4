"""The engine's fault registry: what is broken now, and what that does to the hardware.

:class:`FaultInjector` is ``engine.faults``. Injecting or clearing a fault sets the
hardware models' own fault states (a sensor that NACKs, a frozen sensor, SDA held low)
and tells the engine its chain must be solved afresh; the engine asks the injector,
at a few fixed points of its control tick, for what the faults change there: the bus
voltage, the connected piezo groups and the chain that drives them, the bridges'
supply current, the rotor's holding torque and the vibrators' tuning. The firmware
model is never told about a fault: it finds out from what it measures.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from usmdrive.faults.kinds import (
    BridgeShort,
    Fault,
    FaultConflictError,
    FaultKind,
    GroupOpen,
    LineDelay,
    LineDrop,
    LineFlip,
    ResonanceJump,
    SupplySag,
)
from usmdrive.faults.ports import FaultedHardware
from usmdrive.params.plant import VibratorParams
from usmdrive.power.envelope import EnvelopeChain, channel_loads
from usmdrive.power.pwm import PwmRegisters
from usmdrive.protocol import Vibrator

#: capacitance left at a channel's output when its piezo group is disconnected (cable
#: and connector), F
STRAY_CAPACITANCE_F = 20e-12
#: holding torque of a jammed rotor, N·m (far above anything the contact can produce)
JAM_TORQUE_NM = 100.0
#: kinds that change the analog power chain, which the switch-exact fidelity does not
#: let the engine change (its circuit has no open lead; a resonance jump retunes the
#: vibrators, which that chain follows as it follows the thermal drift, and a sag is the
#: bus its bridges switch)
ENVELOPE_ONLY = frozenset({FaultKind.GROUP_OPEN})


@dataclass(frozen=True)
class LineSettings:
    """The host line's faults now.

    Attributes
    ----------
    drop : float
        Probability a byte is lost, per byte.
    flip : float
        Probability a bit flips, per bit.
    delay_s : float
        Reply delay, s of simulated time.
    """

    drop: float = 0.0
    flip: float = 0.0
    delay_s: float = 0.0


def shoot_through_a(bus_v: float, on_resistance_ohm: float) -> float:
    """Mean bus current of a leg whose low-side switch is shorted, A.

    The leg's high side conducts half of every period (the legs switch at 50 % duty,
    the pulse width is their phase shift) and then shorts the bus through its own
    on-resistance; the stiff bus delivers ``V / R_on`` for that half.
    """
    return 0.5 * bus_v / max(on_resistance_ohm, 1e-6)


class FaultInjector:
    """The active faults of one engine, and their effect on its hardware.

    Parameters
    ----------
    engine : FaultedHardware
        The engine whose hardware the faults act on.
    """

    def __init__(self, engine: FaultedHardware) -> None:
        self._engine = engine
        self._active: dict[tuple, tuple[Fault, float]] = {}
        self._chain: EnvelopeChain | None = None

    # -------------------------------------------------------------- the API
    def inject(self, fault: Fault) -> None:
        """Make ``fault`` active now (replacing an active one of the same kind and target).

        Raises
        ------
        FaultConflictError
            For a fault the engine's fidelity or clock does not model.
        """
        engine = self._engine
        if fault.kind in ENVELOPE_ONLY and engine.switch_exact:
            raise FaultConflictError(
                f"{fault.kind.value} is not modelled in the switch-exact fidelity"
            )
        self._active[fault.key] = (fault, engine.time())
        self._apply()

    def clear(self, kind: FaultKind, target: object = None) -> int:
        """Clear the active faults of ``kind`` (only the one on ``target`` if given).

        Returns
        -------
        int
            How many faults were cleared.
        """
        keys = [k for k in self._active if k[0] is kind and (target is None or k[1] == target)]
        for k in keys:
            del self._active[k]
        if keys:
            self._apply()
        return len(keys)

    def clear_all(self) -> int:
        """Clear every fault; returns how many were active."""
        count = len(self._active)
        self._active.clear()
        self._apply()
        return count

    def active(self) -> tuple[Fault, ...]:
        """The active faults, in the order they were injected."""
        return tuple(f for f, _ in self._active.values())

    def injected_at(self, fault: Fault) -> float:
        """Simulated time at which the active ``fault`` was injected, s."""
        try:
            return self._active[fault.key][1]
        except KeyError as exc:
            raise KeyError(f"{fault.describe()} is not active") from exc

    def line(self) -> LineSettings:
        """What the host line's faults are now."""
        return LineSettings(
            drop=sum(f.probability for f in self._of(LineDrop)),
            flip=sum(f.probability for f in self._of(LineFlip)),
            delay_s=sum(f.delay_s for f in self._of(LineDelay)),
        )

    # ------------------------------------------------- the engine's hooks
    def bus_voltage(self, nominal_v: float) -> float:
        """The bus voltage with the hard switch closed, V."""
        sags = [f.voltage_v for f in self._of(SupplySag)]
        return min(sags) if sags else nominal_v

    def holding_torque_nm(self) -> float:
        """Extra torque holding the rotor (added to the brake's), N·m."""
        return JAM_TORQUE_NM if self._has(FaultKind.ROTOR_JAM) else 0.0

    def connected(self) -> np.ndarray:
        """1 for each piezo group (A, B, A′, B′) connected to its network, 0 if open."""
        out = np.ones(4)
        for f in self._of(GroupOpen):
            out[f.group.index] = 0.0
        return out

    def hardware_chain(self, model: EnvelopeChain) -> EnvelopeChain:
        """The chain that really drives the groups: ``model`` unless a group is open."""
        return model if self._chain is None else self._chain

    def supply_currents(
        self,
        supply: tuple[float, float],
        registers: PwmRegisters,
        bus_v: float,
        amplitude_vpp: float,
    ) -> tuple[float, float]:
        """The bridges' mean supply currents with any shoot-through added, A.

        A shorted switch conducts while its bridge is driven (enabled and the firmware
        asking for an amplitude); with the gates held off nothing flows. The extra
        current is not fed back to the piezo voltages: the protection trips on it
        within a control period.
        """
        shorts = list(self._of(BridgeShort))
        if not shorts or bus_v <= 0.0 or amplitude_vpp <= 0.0:
            return supply
        r_on = self._engine.params.power.bridge.on_resistance_ohm
        out = list(supply)
        for f in shorts:
            k = f.group.index
            if registers.channels[k].enabled:
                out[k // 2] += shoot_through_a(bus_v, r_on)
        return (out[0], out[1])

    def tuned(
        self, stator: VibratorParams, rotor: VibratorParams
    ) -> tuple[VibratorParams, VibratorParams]:
        """The vibrators' parameters with any resonance jump applied."""
        shift = {Vibrator.STAT: 0.0, Vibrator.ROT: 0.0}
        for f in self._of(ResonanceJump):
            for which in (f.vibrator,) if f.vibrator is not None else tuple(shift):
                shift[which] += f.offset_hz
        return (_shifted(stator, shift[Vibrator.STAT]), _shifted(rotor, shift[Vibrator.ROT]))

    # ------------------------------------------------------------ internals
    def _of(self, cls: type) -> Iterable:
        return (f for f, _ in self._active.values() if isinstance(f, cls))

    def _has(self, kind: FaultKind) -> bool:
        return any(k[0] is kind for k in self._active)

    def _apply(self) -> None:
        """Put the hardware models into the state the active faults describe."""
        engine = self._engine
        for i, which in enumerate((Vibrator.STAT, Vibrator.ROT)):
            engine.sensors[i].responsive = (FaultKind.SENSOR_NACK, which) not in self._active
            engine.sensors[i].frozen = (FaultKind.SENSOR_FROZEN, which) in self._active
        engine.i2c.sda_stuck_low = self._has(FaultKind.I2C_STUCK)
        opened = self.connected()
        if np.all(opened == 1.0):
            self._chain = None
        else:
            loads = [tuple(b) for b in channel_loads(engine.params)]
            for k in np.flatnonzero(opened == 0.0):
                _, r1, l1, c1 = loads[k]
                loads[k] = (STRAY_CAPACITANCE_F, r1, l1, c1)
            self._chain = EnvelopeChain(engine.params.power, loads)
        engine.retune()
        engine.hardware_changed()


def _shifted(vibrator: VibratorParams, offset_hz: float) -> VibratorParams:
    if offset_hz == 0.0:
        return vibrator
    return dataclasses.replace(vibrator, resonance_hz=vibrator.resonance_hz + offset_hz)
