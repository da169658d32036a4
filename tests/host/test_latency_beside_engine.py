"""tools/latency_beside_engine.py: a server's round trips alone and beside an engine."""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import pytest

TOOL = Path(__file__).resolve().parents[2] / "tools" / "latency_beside_engine.py"


def _tool():
    spec = importlib.util.spec_from_file_location("latency_beside_engine", TOOL)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.slow  # three servers and a real-clock engine beside the suite's workers
def test_one_round_reports_all_three_cases(capsys) -> None:
    assert _tool().main(["--rounds", "1", "--n", "20"]) == 0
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
        _tool().main(["--rounds", "0"])
    assert exc.value.code == 2
    assert "--rounds must be at least 1" in capsys.readouterr().err
