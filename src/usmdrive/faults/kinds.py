"""The faults that can be injected, each a small frozen dataclass with its arguments.

A fault is identified by its kind and its target (the vibrator or the piezo group it
concerns, or none): injecting a fault whose kind and target are already active
replaces it (a new sag voltage, say). The ``code`` of a kind is how the control port
names it (``SENS:NACK``); see PROTOCOL.md, "Fault injection (control port)".
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, fields
from typing import ClassVar

from usmdrive.errors import UsageError
from usmdrive.protocol import Vibrator

#: largest resonance jump, Hz (the drive range is 40-60 kHz)
MAX_JUMP_HZ = 10000.0
#: longest reply delay on the host line, s
MAX_DELAY_S = 10.0
#: highest bus voltage a sag may go to, V (above it, it would be a surge)
MAX_SAG_V = 100.0


class FaultError(UsageError):
    """A fault that cannot be injected as asked."""


class FaultRangeError(FaultError):
    """A fault argument outside its range."""


class FaultConflictError(FaultError):
    """A fault the running configuration does not model (fidelity, clock)."""


class FaultKind(enum.Enum):
    """Every kind of fault; the value is the control port's short name."""

    SENSOR_NACK = "SENS:NACK"  #: a current sensor no longer acknowledges its address
    SENSOR_FROZEN = "SENS:FROZ"  #: a current sensor answers but its registers freeze
    I2C_STUCK = "I2C:STUCK"  #: SDA held low: no I2C transfer gets through
    BRIDGE_SHORT = "BRID:SHOR"  #: a bridge MOSFET shorted drain to source
    GROUP_OPEN = "PIEZ:OPEN"  #: a piezo group disconnected from its network
    SUPPLY_SAG = "SUPP:SAG"  #: the 12 V bus sags to a given voltage
    ROTOR_JAM = "ROT:JAM"  #: the rotor held mechanically
    RESONANCE_JUMP = "RES:JUMP"  #: the vibrators' resonance moves at once
    LINE_DROP = "LINE:DROP"  #: bytes lost on the host's serial line
    LINE_FLIP = "LINE:FLIP"  #: bits flipped on the host's serial line
    LINE_DELAY = "LINE:DEL"  #: replies to the host held back


class Group(enum.Enum):
    """A piezo group (bridge channel); the value is the control port's keyword."""

    A = "A"
    B = "B"
    AP = "AP"  #: A′, the rotor's first group
    BP = "BP"  #: B′

    @property
    def index(self) -> int:
        """Channel index 0..3 (A, B, A′, B′)."""
        return list(Group).index(self)

    @property
    def label(self) -> str:
        """The group's name as the motor's documentation writes it."""
        return {"AP": "A'", "BP": "B'"}.get(self.value, self.value)


def _probability(name: str, value: float) -> None:
    if not (math.isfinite(value) and 0.0 <= value <= 1.0):
        raise FaultRangeError(f"{name} must be a probability in 0..1, got {value}")


@dataclass(frozen=True)
class Fault:
    """Base of every fault: its kind, and the argument naming its target (if any)."""

    kind: ClassVar[FaultKind]
    #: name of the field that is the fault's target (vibrator or group), if any
    target_field: ClassVar[str | None] = None

    @property
    def target(self) -> enum.Enum | None:
        """The vibrator or group this fault concerns (None: the whole drive)."""
        return None if self.target_field is None else getattr(self, self.target_field)

    @property
    def key(self) -> tuple[FaultKind, enum.Enum | None]:
        """Identity among the active faults."""
        return (self.kind, self.target)

    def describe(self) -> str:
        """Short name and arguments as the control port lists them: ``SUPP:SAG,9.5``."""
        parts = [self.kind.value]
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            parts.append(value.value if isinstance(value, enum.Enum) else repr(float(value)))
        return ",".join(parts)


@dataclass(frozen=True)
class SensorNack(Fault):
    """The vibrator's INA226 no longer acknowledges its address.

    Attributes
    ----------
    vibrator : Vibrator
        Whose sensor (STAT or ROT).
    """

    kind: ClassVar[FaultKind] = FaultKind.SENSOR_NACK
    target_field: ClassVar[str | None] = "vibrator"
    vibrator: Vibrator


@dataclass(frozen=True)
class SensorFrozen(Fault):
    """The vibrator's INA226 answers, but its result registers no longer update.

    Attributes
    ----------
    vibrator : Vibrator
        Whose sensor (STAT or ROT).
    """

    kind: ClassVar[FaultKind] = FaultKind.SENSOR_FROZEN
    target_field: ClassVar[str | None] = "vibrator"
    vibrator: Vibrator


@dataclass(frozen=True)
class I2cStuck(Fault):
    """SDA held low (shorted to ground): bus recovery cannot release it."""

    kind: ClassVar[FaultKind] = FaultKind.I2C_STUCK


@dataclass(frozen=True)
class BridgeShort(Fault):
    """The low-side MOSFET of leg a of a channel's full bridge shorted drain to source.

    Attributes
    ----------
    group : Group
        The channel (A, B, A′, B′).
    """

    kind: ClassVar[FaultKind] = FaultKind.BRIDGE_SHORT
    target_field: ClassVar[str | None] = "group"
    group: Group


@dataclass(frozen=True)
class GroupOpen(Fault):
    """A piezo group disconnected from its matching network (a broken lead).

    Attributes
    ----------
    group : Group
        The group (A, B, A′, B′).
    """

    kind: ClassVar[FaultKind] = FaultKind.GROUP_OPEN
    target_field: ClassVar[str | None] = "group"
    group: Group


@dataclass(frozen=True)
class SupplySag(Fault):
    """The 12 V bus behind the hard switch sags to ``voltage_v``.

    Attributes
    ----------
    voltage_v : float
        Bus voltage during the sag, V (0..100).
    """

    kind: ClassVar[FaultKind] = FaultKind.SUPPLY_SAG
    voltage_v: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.voltage_v) and 0.0 <= self.voltage_v <= MAX_SAG_V):
            raise FaultRangeError(f"sag voltage must be 0..{MAX_SAG_V} V, got {self.voltage_v}")


@dataclass(frozen=True)
class RotorJam(Fault):
    """The rotor held mechanically (it cannot turn, whatever the drive)."""

    kind: ClassVar[FaultKind] = FaultKind.ROTOR_JAM


@dataclass(frozen=True)
class ResonanceJump(Fault):
    """The vibrators' resonance moves by ``offset_hz`` at once.

    Attributes
    ----------
    offset_hz : float
        Shift of the resonance, Hz (negative: lower), |offset| ≤ 10 kHz.
    vibrator : Vibrator or None
        Which vibrator; None for both.
    """

    kind: ClassVar[FaultKind] = FaultKind.RESONANCE_JUMP
    target_field: ClassVar[str | None] = "vibrator"
    offset_hz: float
    vibrator: Vibrator | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.offset_hz) and abs(self.offset_hz) <= MAX_JUMP_HZ):
            raise FaultRangeError(f"resonance jump must be within ±{MAX_JUMP_HZ} Hz, "
                                  f"got {self.offset_hz}")


@dataclass(frozen=True)
class LineDrop(Fault):
    """Each byte on the host's line, either way, is lost with ``probability``.

    Attributes
    ----------
    probability : float
        Per byte, 0..1.
    """

    kind: ClassVar[FaultKind] = FaultKind.LINE_DROP
    probability: float

    def __post_init__(self) -> None:
        _probability("drop probability", self.probability)


@dataclass(frozen=True)
class LineFlip(Fault):
    """Each bit of each byte on the host's line, either way, flips with ``probability``.

    Attributes
    ----------
    probability : float
        Per bit (a bit error rate), 0..1.
    """

    kind: ClassVar[FaultKind] = FaultKind.LINE_FLIP
    probability: float

    def __post_init__(self) -> None:
        _probability("bit flip probability", self.probability)


@dataclass(frozen=True)
class LineDelay(Fault):
    """Replies to the host are held back ``delay_s`` seconds of simulated time.

    Attributes
    ----------
    delay_s : float
        Delay, s (0 < delay ≤ 10).
    """

    kind: ClassVar[FaultKind] = FaultKind.LINE_DELAY
    delay_s: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delay_s) and 0.0 < self.delay_s <= MAX_DELAY_S):
            raise FaultRangeError(f"delay must be in (0, {MAX_DELAY_S}] s, got {self.delay_s}")


#: the dataclass of each kind
FAULT_CLASSES: dict[FaultKind, type[Fault]] = {
    cls.kind: cls for cls in (SensorNack, SensorFrozen, I2cStuck, BridgeShort, GroupOpen,
                              SupplySag, RotorJam, ResonanceJump, LineDrop, LineFlip, LineDelay)
}
