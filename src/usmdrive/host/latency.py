"""Round-trip latency and throughput of the drive's serial link, as a host measures them."""

from __future__ import annotations

import math
import time

from usmdrive.errors import UsageError
from usmdrive.host.client import DriveClient
from usmdrive.host.errors import DriveTimeout
from usmdrive.host.lines import write_port

#: queries kept in flight when measuring sustained throughput (well under 256-byte lines)
PIPELINE_WINDOW = 8


def percentile(values: list[float], q: float) -> float:
    """The ``q``-th percentile (0–100) with linear interpolation between order statistics.

    The same definition as ``numpy.percentile``'s default; written out so the host
    side does not import numpy, whose BLAS thread pool would then be a thread the
    kernel can hand Ctrl-C to, unseen by a prompt blocked reading the terminal.
    """
    if not values:
        raise UsageError("percentile of no values")
    ordered = sorted(values)
    rank = (len(ordered) - 1) * q / 100.0
    low = math.floor(rank)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (rank - low)


def _round_trips_ms(drive: DriveClient, command: str, count: int) -> list[float]:
    """Wall-clock time of ``count`` sequential query/reply round trips, ms each."""
    times = []
    for _ in range(count):
        start = time.perf_counter()
        drive.query(command, check=False)
        times.append((time.perf_counter() - start) * 1e3)
    return times


def _pipelined_rate(drive: DriveClient, command: str, count: int, window: int) -> float:
    """Replies per second with up to ``window`` queries in flight."""
    line = f"{command}\n".encode("ascii")
    link, replies = drive.serial, drive.lines  # the client's own line buffer
    sent = received = 0
    start = time.perf_counter()
    while received < count:
        burst = min(window - (sent - received), count - sent)
        if burst > 0:
            write_port(link, line * burst)  # as the client writes a command
            sent += burst
        if replies.readline(drive.timeout) is None:
            raise DriveTimeout(f"no reply to {command!r} after {received} of {count}")
        received += 1
    return count / (time.perf_counter() - start)


def bench_latency(
    port_path: str, n: int = 200, *, timeout: float = 2.0, window: int = PIPELINE_WINDOW
) -> dict[str, float | int | str]:
    """Measure round-trip latency and sustained command rate on a drive's port.

    Parameters
    ----------
    port_path : str
        Serial port path or pyserial URL of a running drive (or emulator).
    n : int
        Round trips per measured query, ≥ 1.
    timeout : float
        Reply timeout, s.
    window : int
        Queries in flight for the sustained-rate measurement.

    Returns
    -------
    dict
        ``n``; ``idn_p50_ms``, ``idn_p99_ms`` (``*IDN?``), ``speed_p50_ms``,
        ``speed_p99_ms`` (``MEAS:SPE?``): round-trip percentiles, ms;
        ``sequential_per_s``: ``MEAS:SPE?`` round trips per second one at a time;
        ``commands_per_s``: sustained ``MEAS:SPE?`` replies per second with
        ``window`` in flight; ``window``; ``port``.
    """
    if n < 1 or window < 1:
        raise UsageError("n and window must be at least 1")
    with DriveClient(port_path, timeout=timeout, check=False) as drive:
        idn = _round_trips_ms(drive, "*IDN?", n)
        speed = _round_trips_ms(drive, "MEAS:SPE?", n)
        sustained = _pipelined_rate(drive, "MEAS:SPE?", n, window)
    return {
        "port": port_path,
        "n": n,
        "idn_p50_ms": percentile(idn, 50),
        "idn_p99_ms": percentile(idn, 99),
        "speed_p50_ms": percentile(speed, 50),
        "speed_p99_ms": percentile(speed, 99),
        "sequential_per_s": n / (sum(speed) / 1e3),
        "commands_per_s": float(sustained),
        "window": window,
    }
