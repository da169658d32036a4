"""Short runs of tools/fuzz_protocol.py: atheris where it imports, else the Hypothesis fallback."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import pytest

from tests.tool_module import TOOLS, load_tool

TOOL = TOOLS / "fuzz_protocol.py"
#: seconds of the short atheris run in the default suite
CI_SECONDS = 3


def test_each_target_runs_what_its_selector_byte_names() -> None:
    tool = load_tool("fuzz_protocol")
    harness = tool.Harness(None)
    harness(b"\x02\x05*IDN?;:FREQ?\n")  # 2: interpreter, 5: the chunking
    assert harness.last_replies.startswith(b"usmdrive,")
    # one response message for the line: the units joined by ";"
    assert harness.last_replies.endswith(b";47505.93824228029\n")
    assert harness.last_replies.count(b"\n") == 1
    harness(b"\x00\x01" + b"X" * 400 + b"\n")  # framer
    harness(b"\x01FREQ?*IDN?")  # parser
    assert harness.runs == 3 and harness.findings == 0


def test_the_control_target_counts_a_lone_cr_as_a_line_end() -> None:
    # Found by atheris: one command per line, the first accepted and the second
    # refused, was taken for one refused line that changed the faults.
    tool = load_tool("fuzz_protocol")
    harness = tool.Harness(None)
    control = tool.TARGETS.index("control")
    for line in (
        b"FAULT:INJ RES:JUMP,-10000.0\rFAULT:INJ RES:JUMP,1E+999999999\n",
        b"FAULT:INJ RES:JUMP,-10000.0\r\nFAULT:INJ RES:JUMP,1E+999999999\r",
    ):
        harness(bytes([control, 7]) + line)
    assert harness.runs == 2 and harness.findings == 0


def _run(tmp_path: Path, *args: str) -> dict:
    proc = subprocess.run(
        [
            sys.executable,
            str(TOOL),
            "--crash-dir",
            str(tmp_path / "crashes"),
            "--corpus",
            str(tmp_path / "corpus"),
            "--seeds",
            "40",
            *args,
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout)


@pytest.mark.skipif(importlib.util.find_spec("atheris") is None, reason="atheris not installed")
def test_a_short_atheris_run_finds_no_crash(tmp_path: Path) -> None:
    summary = _run(tmp_path, "--max-seconds", str(CI_SECONDS))
    assert summary["fuzzer"] == "atheris"
    assert summary["runs"] > 100
    assert summary["crashes"] == [] and summary["hangs"] == []
    assert summary["corpus_size"] >= summary["seed_inputs_added"] > 0


def test_the_hypothesis_fallback_runs_the_same_targets_and_replays(tmp_path: Path) -> None:
    summary = _run(tmp_path, "--fallback", "--runs", "80", "--coverage")
    assert summary["fuzzer"] == "hypothesis-fallback"
    assert summary["runs"] == 80
    assert summary["crashes"] == []
    cov = summary["coverage_usmdrive_protocol"]
    # Seeds of every command, valid and invalid, plus what was run: over half the layer.
    assert cov["line_percent"] > 65.0 and cov["branch_percent"] > 35.0, cov
    # A saved input (a crash file, say) runs again on its own.
    crash = tmp_path / "crash-example"
    crash.write_bytes(b"\x02\x07FREQ 47.5kHz;:MEAS:SPE?\n\xff\n")
    proc = subprocess.run(
        [sys.executable, str(TOOL), "--replay", str(crash)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout) == {"replayed": 1, "firmware_findings": 0}


@pytest.mark.fuzz
@pytest.mark.skipif(importlib.util.find_spec("atheris") is None, reason="atheris not installed")
def test_a_minute_of_atheris_with_coverage(tmp_path: Path) -> None:
    summary = _run(tmp_path, "--max-seconds", "60", "--coverage")
    assert summary["crashes"] == [] and summary["hangs"] == []
    assert summary["coverage_usmdrive_protocol"]["line_percent"] > 70.0
