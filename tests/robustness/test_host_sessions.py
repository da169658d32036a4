"""A real ``usmdrive serve`` against hosts that come and go, flood and babble.

Each test records the server's descriptors and resident memory before and after
(``/proc/PID``) and puts the figures in its assertion messages; the numbers measured
on the project's machine are in docs/robustness.md.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from tests.robustness.serve_process import ServeProcess, errors, query

IDN_PREFIX = "usmdrive,"
#: resident memory a run may add, KiB: allocator noise and lazily built caches, not a leak
RSS_SLACK_KIB = 4096


def _warm_up(server: ServeProcess) -> None:
    # Lazy imports and caches of the first commands are not what is measured.
    with server.host() as host:
        host.write(b"*CLS\n")
        assert query(host, "*IDN?").startswith(IDN_PREFIX)
        assert query(host, "LOAD:TORQ 0.001;:LOAD:TORQ?") == "0.001"
        assert float(query(host, "LOAD:TORQ 0;:LOAD:TORQ?")) == 0.0
        assert errors(host) == [0]


def _connect_cycles(server: ServeProcess, cycles: int) -> None:
    before = server.baseline_footprint()
    for cycle in range(cycles):
        with server.host() as host:
            # The setting the previous host made is still there (state survives).
            if cycle:
                assert float(query(host, "LOAD:TORQ?")) == pytest.approx((cycle - 1) * 1e-3)
            host.write(f"LOAD:TORQ {cycle * 1e-3:.3f}\n".encode())
    with server.host() as host:
        assert float(query(host, "LOAD:TORQ?")) == pytest.approx((cycles - 1) * 1e-3)
        assert errors(host) == [0]
    after = server.settled_footprint(before.fds)
    figures = f"{cycles} cycles: before {before}, after {after}"
    assert after.fds == before.fds, figures
    assert after.rss_kib - before.rss_kib < RSS_SLACK_KIB, figures


def test_1000_connect_disconnect_cycles_keep_state_fds_and_memory(shared_server) -> None:
    _warm_up(shared_server)
    _connect_cycles(shared_server, 1000)  # all of them: fast enough for the default run


def _vanish_then_reconnect(server: ServeProcess, rounds: int, gap_s: float,
                           rng: np.random.Generator) -> list[str]:
    """Hosts that write part of a line and close; the next host's first command must work."""
    halves = ["*ID", "FREQ 4", "LOAD:TORQ 1", "OUTP O", "SYST:ERR", "MEAS:SPE"]
    failures = []
    with server.host() as host:
        setting = float(query(host, "LOAD:TORQ?"))  # no stale half may change it
    for index in range(rounds):
        half = halves[int(rng.integers(len(halves)))]
        vanishing = server.host()
        vanishing.write(half.encode())
        vanishing.close()
        time.sleep(gap_s)
        with server.host(timeout=2) as host:
            try:
                idn = query(host, "*IDN?")
            except AssertionError:
                idn = "(no reply)"  # joined to the stale half: one error, no reply
            queued = errors(host)
            torque = float(query(host, "LOAD:TORQ?"))
        if not idn.startswith(IDN_PREFIX) or queued != [0] or torque != setting:
            failures.append(f"round {index}: after {half!r}: {idn!r}, errors {queued}, "
                            f"torque {torque}")
    return failures


def test_host_vanishing_mid_line_leaves_nothing_for_the_next_host(shared_server) -> None:
    # A host that reconnects 100 ms after the last one closed (a restarted host takes
    # longer): the server has seen the hang-up by then, even on a loaded machine. A
    # reconnect within the server's reaction time cannot be told apart by the kernel;
    # docs/robustness.md has the measured rate.
    _warm_up(shared_server)
    before = shared_server.baseline_footprint()
    failures = _vanish_then_reconnect(shared_server, 30, 0.1, np.random.default_rng(6))
    after = shared_server.settled_footprint(before.fds)
    assert not failures, "\n".join(failures[:10])
    assert after.fds == before.fds, f"before {before}, after {after}"


def _flood(server: ServeProcess, count: int) -> None:
    """``count`` numbered queries pipelined at once; every reply, in order."""
    with server.host(timeout=30) as host:
        lines = b"".join(f"*ESE {i % 256};*ESE?;:LOAD:TORQ {i * 1e-4:.4f};:LOAD:TORQ?\n"
                         .encode() for i in range(count))
        writer = threading.Thread(target=host.write, args=(lines,), daemon=True)
        writer.start()
        received = bytearray()
        expected_lines = count  # one response message per line (IEEE 488.2 8.4)
        while received.count(b"\n") < expected_lines:
            chunk = host.read(max(1, host.in_waiting or 1))
            if not chunk:
                break
            received += chunk
        writer.join(timeout=30)
        messages = received.decode("ascii").splitlines()
        assert len(messages) == expected_lines, f"{len(messages)} of {expected_lines} replies"
        units = [m.split(";") for m in messages]
        assert all(len(u) == 2 for u in units)
        mask = [int(u[0]) for u in units]
        torque = np.array([float(u[1]) for u in units])
        assert mask == [i % 256 for i in range(count)]
        np.testing.assert_allclose(torque, np.arange(count) * 1e-4, rtol=0, atol=1e-9)
        assert errors(host) == [0]


def test_flood_of_10000_commands_loses_and_reorders_no_reply(shared_server) -> None:
    _warm_up(shared_server)
    before = shared_server.baseline_footprint()
    _flood(shared_server, 10_000)
    after = shared_server.settled_footprint(before.fds)
    figures = f"before {before}, after {after}"
    assert after.fds == before.fds, figures
    assert after.rss_kib - before.rss_kib < RSS_SLACK_KIB, figures


#: what random bytes may legitimately leave on the queue: command and parse errors
#: (a random line can spell a header), execution errors of what it spelled, overrun,
#: invalid character, overflow
_BABBLE_CODES = set(range(-199, -99)) | set(range(-299, -199)) | {-350, -363, -410}


def _babble(server: ServeProcess, megabytes: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    total = int(megabytes * 1024 * 1024)
    with server.host(timeout=30) as host:
        for start in range(0, total, 1 << 20):
            host.write(rng.integers(0, 256, min(1 << 20, total - start), dtype=np.uint8)
                       .tobytes())
        # End whatever random line was open, then a marker: everything before it has
        # been handled once its reply is back. Replies random lines may have spelled
        # wait in the server's bounded output queue meanwhile.
        host.write(b"\n*ESE 173;*ESE?\n")
        drained = bytearray()
        deadline = time.monotonic() + 60
        while not drained.endswith(b"173\n") and time.monotonic() < deadline:
            drained += host.read(host.in_waiting or 1)
        assert drained.endswith(b"173\n"), f"no marker reply after the burst: {drained[-60:]!r}"
        assert query(host, "*ESE 0;*ESE?") == "0"
        count = int(query(host, "SYST:ERR:COUN?"))
        queued = errors(host)
        assert count <= 16, count
        assert len(queued) == count, queued
        assert set(queued) <= _BABBLE_CODES, queued
        assert queued[-1] == -350, queued  # far more than 16 errors: the queue overflowed
        assert errors(host) == [0]
        assert query(host, "*IDN?").startswith(IDN_PREFIX)


def test_ten_megabytes_of_random_bytes_then_the_server_still_answers(shared_server) -> None:
    _warm_up(shared_server)
    before = shared_server.baseline_footprint()
    _babble(shared_server, 10.0, seed=6)
    after = shared_server.settled_footprint(before.fds)
    figures = f"10 MiB: before {before}, after {after}"
    assert after.fds == before.fds, figures
    assert after.rss_kib - before.rss_kib < RSS_SLACK_KIB, figures
