"""Pacing a byte stream to the rate of an asynchronous serial line."""

from __future__ import annotations

import math

#: bits on the wire per byte for 8N1 framing: start bit, 8 data bits, stop bit
BITS_PER_BYTE_8N1 = 10

#: nominal line rate of the drive controller's RS232 port, bit/s
NOMINAL_BAUD = 115200

#: depth of a typical UART FIFO, bytes; the burst a line can absorb at once
UART_FIFO_BYTES = 16


class LinePacer:
    """A token bucket that lets bytes through no faster than a serial line would.

    Parameters
    ----------
    baudrate : float
        Line rate in bit/s.
    now : float
        Current time in s (any monotonic clock) at which the line is idle.
    burst : int
        Bytes that may go at once after the line has been idle (a UART FIFO), ≥ 1.
    bits_per_byte : int
        Bits per character on the wire (10 for 8N1).
    """

    def __init__(
        self,
        baudrate: float,
        now: float,
        *,
        burst: int = UART_FIFO_BYTES,
        bits_per_byte: int = BITS_PER_BYTE_8N1,
    ) -> None:
        if baudrate <= 0 or burst < 1 or bits_per_byte < 1:
            raise ValueError("baudrate, burst and bits_per_byte must be positive")
        self._rate = baudrate / bits_per_byte
        self._burst = float(burst)
        self._credit = float(burst)
        self._stamp = now

    @property
    def bytes_per_second(self) -> float:
        """Sustained character rate, bytes/s."""
        return self._rate

    def _refill(self, now: float) -> None:
        if now > self._stamp:
            self._credit = min(self._burst, self._credit + (now - self._stamp) * self._rate)
            self._stamp = now

    def allowance(self, now: float) -> int:
        """Whole bytes that may be sent at time ``now`` (s)."""
        self._refill(now)
        return max(0, math.floor(self._credit + 1e-9))

    def spend(self, count: int, now: float) -> None:
        """Record that ``count`` bytes went out at time ``now`` (s)."""
        self._refill(now)
        self._credit -= count

    def wait(self, now: float) -> float:
        """Seconds from ``now`` until at least one byte may be sent (0 if one may now)."""
        self._refill(now)
        missing = 1.0 - self._credit
        return 0.0 if missing <= 1e-9 else missing / self._rate
