"""Line faults on the host port: the wrapper around the host's interpreter."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose

from tests.robustness.serve_process import ServeProcess, query
from usmdrive import params
from usmdrive.faults import FaultKind, LineDelay, LineDrop, LineFlip
from usmdrive.faults.line import FaultyLine, LineNoise, corrupt
from usmdrive.protocol import Interpreter
from usmdrive.sim import ClockKind, Engine

P = params.load()


def _line(seed: int = 0) -> tuple[Engine, Interpreter, FaultyLine]:
    engine = Engine(P)
    interp = Interpreter(engine.firmware)
    return (
        engine,
        interp,
        FaultyLine(interp, engine.faults, engine.time, np.random.default_rng(seed)),
    )


def test_a_clean_line_passes_everything() -> None:
    _, _, line = _line()
    assert line.feed(b"*IDN?\n").startswith(b"usmdrive,")
    assert line.held == 0


def test_corrupt_rates_match_the_probabilities() -> None:
    rng = np.random.default_rng(1)
    data = bytes(range(256)) * 400  # 102400 bytes
    kept = corrupt(data, 0.1, 0.0, rng)
    assert_allclose(len(kept) / len(data), 0.9, atol=0.005)  # 3 sigma is 0.0028
    flipped = corrupt(data, 0.0, 0.01, rng)
    bits = np.unpackbits(np.frombuffer(data, np.uint8) ^ np.frombuffer(flipped, np.uint8))
    assert_allclose(bits.mean(), 0.01, rtol=0.05)  # 819200 bits: 3 sigma is 3.3 %
    assert corrupt(data, 0.0, 0.0, rng) == data
    assert corrupt(data, 1.0, 0.0, rng) == b""


def test_dropping_every_byte_silences_the_host() -> None:
    engine, interp, line = _line()
    engine.faults.inject(LineDrop(1.0))
    assert line.feed(b"FREQ 47000\n*IDN?\n") == b""
    assert interp.feed(b"FREQ?\n") != b"47000.0\n"  # the set never arrived
    engine.faults.clear(FaultKind.LINE_DROP)
    assert line.feed(b"*IDN?\n").startswith(b"usmdrive,")


def test_flipped_bits_reach_the_interpreter_as_bad_input() -> None:
    engine, interp, line = _line(seed=3)
    engine.faults.inject(LineFlip(0.05))
    for _ in range(50):
        line.feed(b"FREQ 47000\n")
    # about a third of the 10-byte lines are hit: each lands on the host's own queue
    errors = len(interp.error_queue)
    assert 5 <= errors <= 16
    engine.faults.clear_all()
    assert line.feed(b"SYST:ERR?\n").startswith(b"-")


def test_same_seed_same_corruption() -> None:
    outs = []
    for _ in range(2):
        engine, _, line = _line(seed=7)
        engine.faults.inject(LineFlip(0.02))
        engine.faults.inject(LineDrop(0.02))
        outs.append(b"".join(line.feed(b"*IDN?\n") for _ in range(30)))
    assert outs[0] == outs[1]


def test_delay_holds_replies_in_simulated_time_and_keeps_their_order() -> None:
    engine, _, line = _line()
    engine.faults.inject(LineDelay(0.05))
    assert line.feed(b"*IDN?\n") == b""
    assert line.held > 0
    assert line.feed(b"SYST:TIME?\n") == b""  # still 0 s: nothing is due
    out = line.feed(b"SYST:STEP 0.03\n")
    assert out == b""  # 30 ms of the 50 ms
    out = line.feed(b"SYST:STEP 0.03;TIME?\n")
    # both earlier replies are due at 50 ms; the new one (at 60 ms) waits
    lines = out.decode().splitlines()
    assert lines[0].startswith("usmdrive,")
    assert lines[1] == "0.0"
    assert len(lines) == 2
    out = line.feed(b"SYST:STEP 0.05\n")
    assert out == b"0.06\n"


def test_clearing_the_delay_releases_what_is_held() -> None:
    engine, _, line = _line()
    engine.faults.inject(LineDelay(1.0))
    line.feed(b"*OPC?\n")
    engine.faults.clear(FaultKind.LINE_DELAY)
    assert line.release() == b"1\n"
    assert line.feed(b"*OPC?\n") == b"1\n"


@pytest.mark.parametrize("delay", [0.001, 0.01, 0.2])
def test_the_delay_is_what_was_asked(delay: float) -> None:
    engine, _, line = _line()
    engine.faults.inject(LineDelay(delay))
    line.feed(b"*OPC?\n")
    waited = 0.0
    while not line.release():
        engine.step(0.001)
        waited += 0.001
    assert_allclose(waited, delay, atol=1e-9)


def test_replies_held_by_a_delay_are_bounded() -> None:
    from usmdrive.faults.line import HELD_LIMIT

    engine, _, line = _line()
    engine.faults.inject(LineDelay(10.0))
    for _ in range(3000):  # ~33 bytes of reply each, never a step to release them
        line.feed(b"*IDN?\n")
    assert 0 < line.held <= HELD_LIMIT
    assert line.dropped_replies > 0
    engine.step(10.5)
    out = line.feed(b"")
    kept = out.splitlines()
    assert len(kept) + line.dropped_replies == 3000  # none lost but the counted ones
    assert all(reply.startswith(b"usmdrive,") for reply in kept)  # whole replies only


#: lines a host might send: sets, queries, a step; each query with a fixed answer
_SCRIPT = b"".join(
    f"FREQ {47000 + 10 * k};:FREQ?\nPHAS {k};PHAS?\n*IDN?\nSYST:STEP 0.001;TIME?\n".encode()
    for k in range(12)
)


def _through_the_line(pieces: list[bytes], seed: int = 5) -> tuple[bytes, list, int]:
    engine = Engine(P, ClockKind.VIRTUAL)
    interp = Interpreter(engine.firmware)
    line = FaultyLine(interp, engine.faults, engine.time, np.random.default_rng(seed))
    engine.faults.inject(LineFlip(0.003))
    engine.faults.inject(LineDrop(0.003))
    replies = b"".join(line.feed(piece) for piece in pieces)
    return replies, interp.error_queue.pop_all(), interp.status.esr


def _pieces(data: bytes, sizes: list[int]) -> list[bytes]:
    out, start, index = [], 0, 0
    while start < len(data):
        size = sizes[index % len(sizes)]
        out.append(data[start : start + size])
        start, index = start + size, index + 1
    return out


def test_the_faults_depend_on_the_seed_and_the_bytes_not_the_chunking() -> None:
    whole = _through_the_line([_SCRIPT])
    assert whole[1], "the faults should have hit some lines"  # the test must bite
    assert whole[0] != _through_the_line([_SCRIPT], seed=6)[0]  # the seed matters
    for sizes in ([1], [7], [3, 50, 1, 400], [len(_SCRIPT) // 2]):
        assert _through_the_line(_pieces(_SCRIPT, sizes)) == whole, sizes
    by_line = [line + b"\n" for line in _SCRIPT.split(b"\n")[:-1]]
    assert _through_the_line(by_line) == whole


def test_a_clean_stretch_keeps_the_stream_in_place() -> None:
    # Bytes that pass while no fault is in force use up their draws all the same.
    clean, drawn = LineNoise(np.random.default_rng(9)), LineNoise(np.random.default_rng(9))
    data = bytes(range(256)) * 8
    assert clean.apply(data[:1000], 0.0, 0.0) == data[:1000]
    drawn.apply(data[:1000], 0.0, 1e-300)  # drawn, though nothing flips
    assert clean.apply(data[1000:], 0.01, 0.02) == drawn.apply(data[1000:], 0.01, 0.02)


def _served_through_faults(tmp_path: Path, send) -> bytes:
    """Everything a host reads from ``serve --seed 0`` with LINE:FLIP and LINE:DROP on,
    ``send(host)`` writing :data:`_SCRIPT`; the faults are cleared before a last
    ``*IDN?`` marks the end."""
    control_path = tmp_path / f"control-{time.monotonic_ns()}"
    served = ServeProcess(
        ["--clock", "virtual", "--seed", "0", "--control", str(control_path)], tmp_path
    )
    try:
        with served.host(timeout=10.0) as host, served.host(path=str(control_path)) as control:
            control.write(b"FAULT:INJ LINE:FLIP,0.003;FAULT:INJ LINE:DROP,0.003\n")
            assert query(control, "*OPC?") == "1"
            send(host)
            time.sleep(0.5)  # every byte is through the line before the faults go
            control.write(b"FAULT:CLE ALL\n")
            assert query(control, "*OPC?") == "1"
            host.write(b"*IDN?\n")
            received = host.read_until(b"usmdrive,USM-DV emulator,")
            assert received.endswith(b"usmdrive,USM-DV emulator,"), received[-200:]
            return received
    finally:
        assert served.stop() == 0, served.stderr_text()


def _one_write(host) -> None:
    host.write(_SCRIPT)


def _byte_by_byte(host) -> None:
    for byte in _SCRIPT:
        host.write(bytes([byte]))
        host.flush()


def _lines_2_ms_apart(host) -> None:
    for line in _SCRIPT.split(b"\n")[:-1]:
        host.write(line + b"\n")
        host.flush()
        time.sleep(0.002)


def test_a_live_seeded_line_gives_the_same_bytes_however_they_are_written(tmp_path: Path) -> None:
    outputs = [
        _served_through_faults(tmp_path, send)
        for send in (_one_write, _byte_by_byte, _lines_2_ms_apart)
    ]
    assert outputs[0] == outputs[1] == outputs[2]
    clean = Interpreter(Engine(P, ClockKind.VIRTUAL).firmware).feed(_SCRIPT)
    assert not outputs[0].startswith(clean)  # the faults did hit
