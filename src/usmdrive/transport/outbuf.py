"""A bounded output queue that drops the oldest whole replies when the host stops reading."""

from __future__ import annotations

import re
from collections import deque

#: what ends a reply on the host port (SCPI: LF)
LF = b"\n"


class OutputQueue:
    """Bytes waiting to be written to the host, bounded by whole-line eviction.

    Replies are kept as lines, each ended by one of the ``terminators`` of the
    protocol carried (LF for SCPI; CR or BEL for SLCAN), except possibly the newest,
    which may still be growing. When more than ``limit`` unsent bytes are queued, the
    oldest whole lines are dropped and counted, so a host that never reads costs a
    bounded amount of memory and the lines it does get are never spliced. A line
    whose first bytes have already been written is never dropped as a whole (its
    tail must follow for the host to see a well-formed line); only if that single
    line alone exceeds the limit is its unsent rest cut, as a last resort that keeps
    the bound hard.

    Parameters
    ----------
    limit : int
        Maximum unsent bytes held, ≥ 1.
    terminators : bytes
        The bytes that end a reply, each one on its own (default LF).
    """

    def __init__(self, limit: int, terminators: bytes = LF) -> None:
        if limit < 1:
            raise ValueError("limit must be at least one byte")
        if not terminators:
            raise ValueError("at least one terminator byte is needed")
        self._limit = limit
        self._end = re.compile(b"[" + re.escape(terminators) + b"]")
        self._lines: deque[bytearray] = deque()  # unsent bytes of each line, oldest first
        self._head_started = False  # part of the oldest line is already on the wire
        self._size = 0  # unsent bytes
        self._tail_open = False  # the newest line has no terminator yet
        self._discarding = False  # swallowing the rest of an evicted unterminated line
        self.dropped_lines = 0

    def __len__(self) -> int:
        return self._size

    def __bool__(self) -> bool:
        return self._size > 0

    @property
    def limit(self) -> int:
        """Maximum unsent bytes held."""
        return self._limit

    def push(self, data: bytes) -> None:
        """Queue reply bytes, then evict the oldest lines past the limit."""
        if self._discarding:
            cut = self._end.search(data)
            if cut is None:
                return
            data = data[cut.end() :]
            self._discarding = False
        start = 0
        while start < len(data):
            found = self._end.search(data, start)
            end = -1 if found is None else found.start()
            stop = len(data) if end < 0 else end + 1
            piece = data[start:stop]
            if self._tail_open:
                self._lines[-1] += piece
            else:
                self._lines.append(bytearray(piece))
            self._tail_open = end < 0
            self._size += len(piece)
            start = stop
        self._evict()

    def _evict(self) -> None:
        while self._size > self._limit:
            index = 1 if self._head_started else 0
            if index >= len(self._lines):
                self._cut_head()
                return
            line = self._lines[index]
            was_tail = index == len(self._lines) - 1
            del self._lines[index]
            self._size -= len(line)
            self.dropped_lines += 1
            if was_tail and self._tail_open:
                self._tail_open = False
                self._discarding = True

    def _cut_head(self) -> None:
        # Only a partially written line is left and it alone is over the limit.
        head = self._lines.popleft()
        self._size -= len(head)
        self._head_started = False
        self.dropped_lines += 1
        if self._tail_open:
            self._tail_open = False
            self._discarding = True

    def clear(self) -> int:
        """Drop everything queued (the host it was for is gone); return the bytes dropped.

        Not counted in :attr:`dropped_lines`, which counts evictions for a slow host.
        """
        size = self._size
        self._lines.clear()
        self._size = 0
        self._head_started = False
        # The handler may still be in the middle of a line: its rest is not for
        # the next host either.
        self._discarding = self._tail_open or self._discarding
        self._tail_open = False
        return size

    def peek(self, count: int) -> bytes:
        """Up to ``count`` of the oldest unsent bytes, without removing them."""
        chunks = []
        remaining = count
        for line in self._lines:
            if remaining <= 0:
                break
            piece = line[:remaining]
            chunks.append(bytes(piece))
            remaining -= len(piece)
        return b"".join(chunks)

    def consume(self, count: int) -> None:
        """Remove ``count`` bytes that were written (must not exceed ``len(self)``)."""
        if count > self._size:
            raise ValueError("cannot consume more bytes than are queued")
        self._size -= count
        while count > 0:
            head = self._lines[0]
            if count < len(head):
                del head[:count]
                self._head_started = True
                return
            count -= len(head)
            if len(self._lines) == 1 and self._tail_open:
                # The rest of this line is still to come from the handler.
                head.clear()
                self._head_started = True
                return
            self._lines.popleft()
            self._head_started = False
