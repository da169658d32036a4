"""Fault injection: break the emulated hardware on purpose and see the firmware react.

One model, two front ends. In Python, ``engine.faults`` is a :class:`FaultInjector`::

    from usmdrive.faults import SensorNack, SupplySag
    from usmdrive.protocol import Vibrator

    engine.faults.inject(SensorNack(Vibrator.STAT))
    engine.faults.inject(SupplySag(9.0))
    engine.faults.clear(FaultKind.SENSOR_NACK)
    engine.faults.clear_all()

``usmdrive serve --control PATH`` serves the same model on a second pty, which the
host never sees, with a small SCPI-style command set (:mod:`usmdrive.faults.control`);
the line faults (dropped bytes, flipped bits, delayed replies) act on the host's port
through :class:`FaultyLine`, a wrapper around the host's interpreter.
"""

from usmdrive.faults.injector import FaultInjector, LineSettings
from usmdrive.faults.kinds import (
    FAULT_CLASSES,
    BridgeShort,
    Fault,
    FaultConflictError,
    FaultError,
    FaultKind,
    FaultRangeError,
    Group,
    GroupOpen,
    I2cStuck,
    LineDelay,
    LineDrop,
    LineFlip,
    ResonanceJump,
    RotorJam,
    SensorFrozen,
    SensorNack,
    SupplySag,
)

__all__ = [
    "FAULT_CLASSES",
    "BridgeShort",
    "Fault",
    "FaultConflictError",
    "FaultError",
    "FaultInjector",
    "FaultKind",
    "FaultRangeError",
    "Group",
    "GroupOpen",
    "I2cStuck",
    "LineDelay",
    "LineDrop",
    "LineFlip",
    "LineSettings",
    "ResonanceJump",
    "RotorJam",
    "SensorFrozen",
    "SensorNack",
    "SupplySag",
]
