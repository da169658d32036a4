"""Wiring the CAN bench to a front end: what ``usmdrive serve --can SPEC`` does.

``SPEC`` is one of:

- ``virtual:CHANNEL`` — python-can's in-process ``virtual`` interface (library use and
  tests in one process);
- ``slcan`` — an emulated SLCAN adapter on a pty of its own, served from the main
  loop beside the host port; any process opens it with
  ``can.Bus(interface="slcan", channel=PATH)``;
- ``socketcan:IFACE`` — a kernel CAN interface (``vcan0``), Linux only.
"""

from __future__ import annotations

import os
import sys
from typing import TYPE_CHECKING

import can

from usmdrive.bench.can.errors import CanSpecError
from usmdrive.bench.can.node import CanBench
from usmdrive.bench.can.slcan import REPLY_ENDS, SlcanAdapter, SlcanBus
from usmdrive.transport import PtyPort, PtyServer

if TYPE_CHECKING:
    from usmdrive.sim import Engine

#: unsent bytes the adapter's pty server holds at most (ample for a virtual-time burst)
SLCAN_OUTPUT_LIMIT = 1 << 18
#: unsent bytes beyond which bus frames are dropped whole and flagged as an overrun
#: (below the server's limit, so the adapter, not the queue, decides what is lost)
SLCAN_BACKLOG_LIMIT = 1 << 17

USAGE = "virtual:CHANNEL, slcan or socketcan:IFACE"


class SlcanPort:
    """The handler of the adapter's pty: SLCAN commands in, and received frames acted on.

    Frames the host sends are handed to the bench at once, so a brake set point takes
    effect before the next tick even while virtual time stands still.
    """

    def __init__(self, adapter: SlcanAdapter) -> None:
        self.adapter = adapter
        self.bench: CanBench | None = None

    def discard_input(self) -> None:
        self.adapter.discard_input()

    def feed(self, data: bytes) -> bytes:
        reply = self.adapter.feed(data)
        if self.bench is not None and self.adapter.inbox:
            self.bench.poll()
        return reply


def _slcan(engine: Engine) -> tuple[CanBench, PtyServer]:
    port = PtyPort()
    try:
        # A host that went away without closing the channel leaves frames unread in the
        # pty; the next host's open drops them.
        adapter = SlcanAdapter(clock=lambda: engine.time_s, on_open=port.discard_to_host)
        handler = SlcanPort(adapter)
        server = PtyServer(port, handler, output_limit=SLCAN_OUTPUT_LIMIT,
                           reply_ends=REPLY_ENDS)
    except BaseException:
        port.close()
        raise
    try:
        bus = SlcanBus(adapter, server.send, backlog=lambda: server.pending_output,
                       backlog_limit=SLCAN_BACKLOG_LIMIT, channel=port.path)
        handler.bench = CanBench(engine, bus)
    except BaseException:
        server.close()
        raise
    return handler.bench, server


def _interface_exists(name: str) -> bool:
    return os.path.exists(os.path.join("/sys/class/net", name))


def attach_can(spec: str, engine: Engine) -> tuple[CanBench, PtyServer | None]:
    """Put the engine's bench on the CAN front end ``spec``.

    Parameters
    ----------
    spec : str
        ``virtual:CHANNEL``, ``slcan`` or ``socketcan:IFACE``.
    engine : Engine
        The emulator whose bench goes on the bus (the bench is attached as an
        observer).

    Returns
    -------
    (CanBench, PtyServer or None)
        The bench node (its :meth:`~CanBench.close` shuts the bus down) and, for
        ``slcan``, the adapter's pty server, to be served as a companion of the host
        port and closed by the caller.

    Raises
    ------
    CanSpecError
        ``spec`` is malformed, or the interface does not exist or cannot be opened.
    """
    kind, colon, channel = spec.partition(":")
    if kind == "slcan":
        if colon:
            raise CanSpecError(f"--can slcan takes no channel (got {spec!r}); "
                               "the adapter's pty path is printed on stdout")
        return _slcan(engine)
    if kind not in ("virtual", "socketcan"):
        raise CanSpecError(f"unknown CAN front end {spec!r}; one of {USAGE}")
    if not channel:
        raise CanSpecError(f"--can {kind} needs a channel: {kind}:NAME")
    if kind == "socketcan":
        if not sys.platform.startswith("linux"):
            raise CanSpecError("socketcan needs Linux")
        if not _interface_exists(channel):
            raise CanSpecError(f"no network interface {channel!r} (for a virtual one: "
                               f"ip link add dev {channel} type vcan && ip link set up {channel})")
        try:
            bus = can.Bus(interface="socketcan", channel=channel)
        except (can.CanError, OSError) as exc:
            raise CanSpecError(f"cannot open socketcan {channel}: {exc}") from exc
    else:
        # Simulated time stamps survive the hop to the other virtual buses.
        bus = can.Bus(interface="virtual", channel=channel, preserve_timestamps=True)
    try:
        return CanBench(engine, bus), None
    except BaseException:
        bus.shutdown()
        raise
