"""Chain benchmark: the engine (firmware + envelope chain + plant) in virtual time.

10 s simulated: soft start in STAT mode at 47.5 kHz, 300 Vpp, then load steps
0 → 0.1 → 0.2 → 0.3 N·m every 2.5 s, through the protocol as a host would drive it.
The scenario runs ``REPEATS`` times from a fresh engine; ``chain_rtf`` is the fastest run
(the least disturbed by whatever else the machine does) and ``chain_rtf_median`` the
median.
"""

from __future__ import annotations

import statistics
import time

from usmdrive.params import Params
from usmdrive.protocol import Interpreter
from usmdrive.sim import Engine

#: runs of the scenario
REPEATS = 3


def run(params: Params) -> dict[str, float]:
    """``chain_rtf`` (fastest of ``REPEATS`` runs) and ``chain_rtf_median``: simulated
    seconds per wall second of the whole engine; the final speed, rpm."""
    rtfs = []
    speed = 0.0
    for _ in range(REPEATS):
        rtf, speed = _once(params)
        rtfs.append(rtf)
    return {"chain_rtf": max(rtfs), "chain_rtf_median": statistics.median(rtfs),
            "chain_final_speed_rpm": speed}


def _once(params: Params) -> tuple[float, float]:
    engine = Engine(params)
    interp = Interpreter(engine.firmware)
    start = time.perf_counter()
    interp.feed(b"OUTP ON\n")
    for torque in (0.0, 0.1, 0.2, 0.3):
        interp.feed(f"LOAD:TORQ {torque}\nSYST:STEP 2.5\n".encode())
    wall = time.perf_counter() - start
    speed = float(interp.feed(b"MEAS:SPE?\n"))
    return engine.time_s / wall, speed
