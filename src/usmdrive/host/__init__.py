"""The host side: a client API over pyserial that speaks only the serial protocol."""

from usmdrive.host.client import DriveClient, Exchange, Vibrator
from usmdrive.host.errors import (
    ClockMismatchError,
    DriveConnectionError,
    DriveError,
    DriveProtocolError,
    DriveTimeout,
)
from usmdrive.host.latency import bench_latency
from usmdrive.host.replies import Identity, parse_error_reply

__all__ = [
    "ClockMismatchError",
    "DriveClient",
    "DriveConnectionError",
    "DriveError",
    "DriveProtocolError",
    "DriveTimeout",
    "Exchange",
    "Identity",
    "Vibrator",
    "bench_latency",
    "parse_error_reply",
]
