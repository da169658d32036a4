"""Device-specific error codes (positive, as SCPI reserves) raised by the firmware."""

from __future__ import annotations

import enum


class DeviceError(enum.IntEnum):
    """Positive SCPI codes of the drive's own faults; texts in :data:`TEXT`."""

    OVERCURRENT = 101
    SENSOR_NACK = 102
    STALLED = 104
    SENSOR_FROZEN = 105
    UNDERVOLTAGE = 106
    GROUP_OPEN = 107


TEXT = {
    DeviceError.OVERCURRENT: "Overcurrent trip",
    DeviceError.SENSOR_NACK: "Current sensor not answering",
    DeviceError.STALLED: "Rotor stalled",
    DeviceError.SENSOR_FROZEN: "Current sensor reading frozen",
    DeviceError.UNDERVOLTAGE: "Bus undervoltage",
    DeviceError.GROUP_OPEN: "Piezo group open",
}
