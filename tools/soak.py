"""Soak a real ``usmdrive serve``: reconnects, vanishing hosts, floods, random bytes.

Full-size versions of the robustness tests, with the figures printed as JSON (for
docs/robustness.md): the server's descriptors and resident memory before and after
each run, and how often a host that reconnects within ``gap`` seconds of a host that
vanished mid-line finds its first line joined to the stale half.

    python tools/soak.py [--cycles 1000] [--flood 10000] [--babble-mib 10] [--seed 6]

``--all-ports --seconds N`` instead runs every port of one server at once for N
seconds (host flood, control-port and SLCAN fuzz, reconnects on each, the log on a
nearly full filesystem; see ``tools/soak_ports.py``) and prints its figures: server
descriptors and RSS, crashes, and the log's rows offered, written, left out and lost.

    python tools/soak.py --all-ports --seconds 60 [--log-limit-kib 256]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from tests.robustness import test_host_sessions as sessions
from tests.robustness.serve_process import ServeProcess, errors
from tools.soak_ports import all_ports


def _measured(name: str, server: ServeProcess, run) -> dict[str, object]:
    before = server.footprint()
    start = time.perf_counter()
    outcome = run()
    after = server.footprint()
    return {
        "run": name,
        "wall_s": round(time.perf_counter() - start, 3),
        "fds_before": before.fds,
        "fds_after": after.fds,
        "rss_kib_before": before.rss_kib,
        "rss_kib_after": after.rss_kib,
        **(outcome or {}),
    }


def _glue_rate(server: ServeProcess, rounds: int, gap_s: float) -> dict[str, object]:
    joined = 0
    for _ in range(rounds):
        vanishing = server.host(timeout=2)
        vanishing.write(b"FREQ 4")
        vanishing.close()
        if gap_s:
            time.sleep(gap_s)
        with server.host(timeout=0.5) as host:
            host.write(b"*IDN?\n")
            ok = host.readline().startswith(b"usmdrive,")
            ok = errors(host) == [0] and ok
        joined += not ok
    return {"gap_s": gap_s, "rounds": rounds, "joined": joined}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=1000)
    parser.add_argument("--vanish", type=int, default=100)
    parser.add_argument("--flood", type=int, default=10_000)
    parser.add_argument("--babble-mib", type=float, default=10.0)
    parser.add_argument("--glue-rounds", type=int, default=100)
    parser.add_argument("--seed", type=int, default=6)
    parser.add_argument(
        "--all-ports", action="store_true", help="every port of one server at once, for --seconds"
    )
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument(
        "--log-limit-kib", type=int, default=256, help="file size limit of the --all-ports log, KiB"
    )
    args = parser.parse_args(argv)
    if args.all_ports:
        with tempfile.TemporaryDirectory() as work:
            figures = all_ports(
                args.seconds, Path(work), seed=args.seed, log_limit_kib=args.log_limit_kib
            )
        print(json.dumps(figures, indent=1))
        return 0 if figures["crashes"] == 0 and figures["log"]["lost"] == 0 else 1
    results = []
    with tempfile.TemporaryDirectory() as work:
        server = ServeProcess(["--clock", "virtual"], Path(work))
        try:
            sessions._warm_up(server)
            results.append(
                _measured(
                    "connect cycles", server, lambda: sessions._connect_cycles(server, args.cycles)
                )
            )
            rng = np.random.default_rng(args.seed)
            results.append(
                _measured(
                    "vanish mid-line, 100 ms gap",
                    server,
                    lambda: {
                        "failures": len(
                            sessions._vanish_then_reconnect(server, args.vanish, 0.1, rng)
                        )
                    },
                )
            )
            results.append(_measured("flood", server, lambda: sessions._flood(server, args.flood)))
            results.append(
                _measured(
                    "random bytes",
                    server,
                    lambda: sessions._babble(server, args.babble_mib, args.seed),
                )
            )
            for gap in (0.0, 0.001, 0.005, 0.02):
                results.append(
                    _measured(
                        "reconnect glue",
                        server,
                        lambda gap=gap: _glue_rate(server, args.glue_rounds, gap),
                    )
                )
        finally:
            code = server.stop()
    print(json.dumps({"exit_code": code, "results": results}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
