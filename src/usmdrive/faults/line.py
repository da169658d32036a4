"""Line faults on the host's serial port: a handler wrapper around its interpreter.

:class:`FaultyLine` sits between the transport and the host's
:class:`~usmdrive.protocol.Interpreter`. With the line faults of the engine's
injector in force it loses bytes and flips bits in both directions (host to drive
before the interpreter frames them, drive to host on the replies), and holds replies
back for a delay in simulated time: a held reply is released by the first ``feed``
(or :meth:`FaultyLine.release`) that finds simulated time past its release time.
Replies stay in order: a reply never overtakes one held before it.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from usmdrive.transport.pty_server import Handler

if TYPE_CHECKING:
    from usmdrive.faults.injector import FaultInjector

#: most reply bytes a LINE:DEL fault holds (the host port's own output limit)
HELD_LIMIT = 64 * 1024
#: bits per byte on the line that can flip (8N1: the data bits)
DATA_BITS = 8
#: uniform draws per byte of the stream: whether it is lost, then one per data bit
DRAWS_PER_BYTE = 1 + DATA_BITS


def corrupt(data: bytes, drop: float, flip: float, rng: np.random.Generator) -> bytes:
    """``data`` with each byte lost with probability ``drop`` and each bit of the
    survivors flipped with probability ``flip``.

    Every byte takes :data:`DRAWS_PER_BYTE` uniform draws from ``rng``, lost or not, so
    which bytes are hit depends only on the generator's state and the byte's place in
    the stream: a stream corrupted piece by piece with one generator gives the same
    bytes however it is cut. With no fault in force nothing is drawn (see
    :class:`LineNoise` for a stream that keeps its place then too).
    """
    if not data or (drop <= 0.0 and flip <= 0.0):
        return data
    raw = np.frombuffer(data, dtype=np.uint8)
    draws = rng.random((raw.size, DRAWS_PER_BYTE))
    if flip > 0.0:
        # bit j of a byte flips on its draw j + 1 (little-endian bit order)
        raw = raw ^ np.packbits(draws[:, 1:] < flip, axis=1, bitorder="little")[:, 0]
    return raw[draws[:, 0] >= drop].tobytes()


class LineNoise:
    """The faults of one direction of the line, drawn per byte of its stream.

    Byte *k* of the stream always takes draws *k*·9 … *k*·9 + 8 of the generator,
    whether a fault is in force or not (the generator is advanced past a clean
    stretch), so a seed and the bytes decide the outcome, whatever the chunking and
    whenever a fault is injected.

    Parameters
    ----------
    rng : numpy.random.Generator
        This direction's own stream; its bit generator must support ``advance``
        (PCG64, the default, does: one 64-bit step per uniform draw).
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng

    def apply(self, data: bytes, drop: float, flip: float) -> bytes:
        """``data`` through the line; the stream's place moves on by ``len(data)``."""
        if data and drop <= 0.0 and flip <= 0.0:
            self._rng.bit_generator.advance(len(data) * DRAWS_PER_BYTE)
            return data
        return corrupt(data, drop, flip, self._rng)


class FaultyLine:
    """The host port's handler: the interpreter behind a faulty line.

    Parameters
    ----------
    handler : Handler
        The host's interpreter (``feed(bytes) -> bytes``).
    faults : FaultInjector
        Where the line faults in force are read from.
    clock : callable
        Simulated time now, s (the engine's ``time``).
    rng : numpy.random.Generator
        Decides which bytes are lost and which bits flip: one independent stream is
        spawned from it for each direction, each drawn per byte (:class:`LineNoise`).
    """

    def __init__(
        self,
        handler: Handler,
        faults: FaultInjector,
        clock: Callable[[], float],
        rng: np.random.Generator,
    ) -> None:
        self._handler = handler
        self._faults = faults
        self._clock = clock
        to_drive, to_host = rng.spawn(2)
        self._to_drive = LineNoise(to_drive)
        self._to_host = LineNoise(to_host)
        self._held: deque[tuple[float, bytes]] = deque()
        #: whole replies dropped because the held ones exceeded HELD_LIMIT
        self.dropped_replies = 0

    @property
    def held(self) -> int:
        """Reply bytes held back now."""
        return sum(len(b) for _, b in self._held)

    def next_release_s(self) -> float | None:
        """Simulated time at which the oldest held reply is due, s; None if none is held."""
        return self._held[0][0] if self._held else None

    def feed(self, data: bytes) -> bytes:
        """Host bytes in (through the line), reply bytes out (through the line)."""
        line = self._faults.line()
        reply = self._handler.feed(self._to_drive.apply(data, line.drop, line.flip))
        reply = self._to_host.apply(reply, line.drop, line.flip)
        if reply:
            release = self._clock() + line.delay_s
            if self._held:
                release = max(release, self._held[-1][0])
            if self.held + len(reply) > HELD_LIMIT:
                # a host that floods a delayed line and never lets time pass: the oldest
                # whole replies go, as the port's own output queue drops them
                while self._held and self.held + len(reply) > HELD_LIMIT:
                    self._held.popleft()
                    self.dropped_replies += 1
            self._held.append((release, reply))
        return self.release()

    def discard_input(self) -> None:
        """The host hung up: forget its partial line and the replies held for it."""
        discard = getattr(self._handler, "discard_input", None)
        if callable(discard):
            discard()
        self._held.clear()

    def release(self) -> bytes:
        """The held replies that are due now (all of them once no delay is in force)."""
        now = self._clock()
        immediate = self._faults.line().delay_s <= 0.0
        out = []
        while self._held and (immediate or self._held[0][0] <= now + 1e-12):
            out.append(self._held.popleft()[1])
        return b"".join(out)
