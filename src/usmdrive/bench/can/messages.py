"""The bench's CAN messages, as the DBC file shipped with the package defines them.

One message per instrument reading (velocimeter, dynamometer, thermocouples), a
status message, and the brake set point the bench receives. Broadcast periods are
the DBC's ``GenMsgCycleTime`` attribute (ms of simulated time).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from importlib import resources
from pathlib import Path

import can
import cantools
from cantools.database.can import Database

from usmdrive.bench.can.errors import CanBenchError, CanFrameError

#: resource name of the DBC file in ``usmdrive.data``
DBC_RESOURCE = "bench.dbc"

#: dynamometer brake set point, host -> bench (N*m)
BRAKE_CMD = "BENCH_BRAKE_CMD"
#: laser velocimeter, rpm
SPEED = "BENCH_SPEED"
#: dynamometer: shaft torque, applied brake, mechanical power
TORQUE = "BENCH_TORQUE"
#: thermocouples: stator, rotor, ambient, degC
TEMPS = "BENCH_TEMPS"
#: counters and flags of the bench node
STATUS = "BENCH_STATUS"

#: the messages the bench sends periodically, in the order a burst lists them
BROADCAST: tuple[str, ...] = (SPEED, TORQUE, TEMPS, STATUS)


def dbc_path() -> Path:
    """Path of the shipped DBC file, for CAN tools that want a file (installed package)."""
    return Path(str(resources.files("usmdrive.data").joinpath(DBC_RESOURCE)))


def load_database() -> Database:
    """The bench's message database, parsed from the shipped DBC file."""
    text = resources.files("usmdrive.data").joinpath(DBC_RESOURCE).read_text(encoding="utf-8")
    database = cantools.database.load_string(text, database_format="dbc")
    if not isinstance(database, Database):
        raise CanBenchError(f"{DBC_RESOURCE} is not a CAN database")
    return database


def cycle_times_s(database: Database, names: tuple[str, ...] = BROADCAST) -> dict[str, float]:
    """Broadcast period of each named message, s (the DBC's ``GenMsgCycleTime`` in ms).

    Raises
    ------
    CanBenchError
        A message is missing or has no positive cycle time.
    """
    periods: dict[str, float] = {}
    for name in names:
        try:
            message = database.get_message_by_name(name)
        except KeyError as exc:
            raise CanBenchError(f"the CAN database has no message {name}") from exc
        if not message.cycle_time or message.cycle_time <= 0:
            raise CanBenchError(f"{name} has no GenMsgCycleTime")
        periods[name] = message.cycle_time / 1000.0
    return periods


def encode(database: Database, name: str, values: Mapping[str, float], *,
           timestamp: float = 0.0) -> can.Message:
    """One frame of message ``name`` carrying ``values`` (physical units, saturated).

    A reading outside a signal's range is sent as the range's end, as an instrument's
    output saturates.

    Parameters
    ----------
    database : Database
        The bench's messages.
    name : str
        Message name (``BENCH_SPEED`` ...).
    values : mapping
        Every signal of the message, in its DBC unit.
    timestamp : float
        The frame's time stamp, s (simulated time for the bench's broadcasts).

    Raises
    ------
    CanFrameError
        A value is not finite, or a signal is missing.
    """
    message = database.get_message_by_name(name)
    clipped: dict[str, float] = {}
    for signal in message.signals:
        try:
            value = float(values[signal.name])
        except KeyError as exc:
            raise CanFrameError(f"{name}: no value for signal {signal.name}") from exc
        if not math.isfinite(value):
            raise CanFrameError(f"{name}.{signal.name} is not finite: {value}")
        if signal.minimum is not None:
            value = max(value, float(signal.minimum))
        if signal.maximum is not None:
            value = min(value, float(signal.maximum))
        if signal.is_float is False and signal.scale == 1 and signal.offset == 0:
            value = round(value)  # counters and flags are integers on the wire
        clipped[signal.name] = value
    data = message.encode(clipped, scaling=True, strict=True)
    return can.Message(arbitration_id=message.frame_id, is_extended_id=message.is_extended_frame,
                       data=data, timestamp=timestamp)


def decode(database: Database, frame: can.Message) -> tuple[str, dict[str, float]]:
    """Name and physical signal values of one of the bench's frames.

    The frame must match its message exactly: identifier and its kind (standard or
    extended), a data frame (not remote, not error), the DBC's length.

    Raises
    ------
    CanFrameError
        The frame is not one of the bench's messages or is not well formed.
    """
    try:
        message = database.get_message_by_frame_id(frame.arbitration_id)
    except KeyError as exc:
        raise CanFrameError(f"no bench message has identifier 0x{frame.arbitration_id:X}") \
            from exc
    if frame.is_extended_id != message.is_extended_frame:
        raise CanFrameError(f"{message.name}: wrong identifier kind")
    if frame.is_error_frame or frame.is_remote_frame:
        raise CanFrameError(f"{message.name}: not a data frame")
    if len(frame.data) != message.length:
        raise CanFrameError(f"{message.name}: {len(frame.data)} data bytes, "
                            f"expected {message.length}")
    try:
        values = message.decode(bytes(frame.data), decode_choices=False, scaling=True)
    except cantools.database.DecodeError as exc:  # pragma: no cover - length checked above
        raise CanFrameError(f"{message.name}: {exc}") from exc
    return message.name, {key: float(value) for key, value in values.items()}  # type: ignore[arg-type]
