"""The test bench on CAN: its instruments' readings broadcast, its brake set from the bus.

The messages are defined in the DBC file shipped with the package
(:func:`dbc_path`, :func:`load_database`); :class:`CanBench` is the bench's node on
any python-can bus; :func:`attach_can` wires it to a front end (``virtual``,
``slcan`` on a pty of its own, ``socketcan``); :class:`SlcanAdapter` is the adapter
side of the SLCAN protocol. See docs/can.md.
"""

from usmdrive.bench.can.attach import attach_can
from usmdrive.bench.can.errors import CanBenchError, CanFrameError, CanSpecError
from usmdrive.bench.can.messages import (
    BRAKE_CMD,
    BROADCAST,
    SPEED,
    STATUS,
    TEMPS,
    TORQUE,
    cycle_times_s,
    dbc_path,
    decode,
    encode,
    load_database,
)
from usmdrive.bench.can.node import BenchCounters, CanBench, brake_range_nm
from usmdrive.bench.can.schedule import BroadcastSchedule
from usmdrive.bench.can.slcan import SlcanAdapter, SlcanBus

__all__ = [
    "BRAKE_CMD",
    "BROADCAST",
    "SPEED",
    "STATUS",
    "TEMPS",
    "TORQUE",
    "BenchCounters",
    "BroadcastSchedule",
    "CanBench",
    "CanBenchError",
    "CanFrameError",
    "CanSpecError",
    "SlcanAdapter",
    "SlcanBus",
    "attach_can",
    "brake_range_nm",
    "cycle_times_s",
    "dbc_path",
    "decode",
    "encode",
    "load_database",
]
