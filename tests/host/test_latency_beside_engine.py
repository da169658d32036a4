"""tools/latency_beside_engine.py: a server's round trips alone and beside an engine."""

from __future__ import annotations

import re
import sys

import pytest
from tests.tool_module import load_tool


@pytest.mark.slow  # three servers and a real-clock engine beside the suite's workers
def test_one_round_reports_all_three_cases(capsys) -> None:
    assert load_tool("latency_beside_engine").main(["--rounds", "1", "--n", "20"]) == 0
    lines = capsys.readouterr().out.splitlines()[1:]
    cases = {}
    for line in lines:
        name, p50, p99, rate = re.match(r"(.+?)\s+([\d.]+)\s+([\d.]+)\s+(\d+)$", line).groups()
        cases[name] = (float(p50), float(p99), float(rate))
    assert set(cases) == {"virtual alone", "virtual beside an engine", "real clock (the engine)"}
    for p50, p99, rate in cases.values():
        assert 0.0 < p50 <= p99 and rate > 0.0


def test_bad_arguments_exit_with_a_message(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        load_tool("latency_beside_engine").main(["--rounds", "0"])
    assert exc.value.code == 2
    assert "--rounds must be at least 1" in capsys.readouterr().err


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="threads are read from /proc")
def test_pin_process_restricts_every_thread_of_the_process() -> None:
    import os
    import subprocess

    child = subprocess.Popen(
        [sys.executable, "-c", "import threading, time\n"
         "t = threading.Thread(target=time.sleep, args=(30,)); t.start()\n"
         "print('ready', flush=True); t.join()"],
        stdout=subprocess.PIPE, text=True,
    )
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        first = min(os.sched_getaffinity(0))
        load_tool("latency_beside_engine").pin_process(child.pid, {first})
        tids = [int(t) for t in os.listdir(f"/proc/{child.pid}/task")]
        assert len(tids) == 2  # the main thread and the sleeper
        assert all(os.sched_getaffinity(tid) == {first} for tid in tids)
    finally:
        child.kill()
        child.wait()
