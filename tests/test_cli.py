"""The command line itself: usage, option values starting with '-', and what each
command tells the user (sources, progress, rows kept on Ctrl-C)."""

from __future__ import annotations

import argparse
import io
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tests.cli_process import CliProcess
from usmdrive import cli, jit
from usmdrive.errors import UsmdriveError

#: values a range or list option may start with '-'
DASHED = ["-180:180:15", "-1e-3", "-5,0,5", "-.5", "-3"]
#: what each command needs besides the option under test
REQUIRED = {
    "sweep": ["load"],
    "host": ["PORT"],
    "track": ["PORT"],
    "report": ["DIR"],
    "scope": ["--out", "DIR"],
}


def _value_options() -> list[tuple[str, str, str]]:
    """(command, option, dest) of every option of every command that takes one value."""
    parser = cli.build_parser()
    (sub,) = (a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    out = []
    for name, p in sub.choices.items():
        for action in p._actions:
            if action.option_strings and action.nargs is None and action.dest != "help":
                out.append((name, action.option_strings[-1], action.dest))
    return out


def test_no_arguments_print_the_usage_and_exit_2() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "usmdrive"], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.startswith("usage: usmdrive ")
    assert "serve" in done.stderr and "sweep" in done.stderr
    assert done.stderr.splitlines()[-1].startswith("usmdrive: error: ")


@pytest.mark.parametrize(("command", "option", "dest"), _value_options())
def test_every_option_takes_a_value_starting_with_a_dash(command, option, dest, capsys) -> None:
    parser = cli.build_parser()
    for value in DASHED:
        for argv in (
            [command, *REQUIRED.get(command, []), option, value],
            [command, *REQUIRED.get(command, []), f"{option}={value}"],
        ):
            try:
                args = parser.parse_args(argv)
            except SystemExit:
                err = capsys.readouterr().err
                # a type or choice may refuse the value; never as a missing value
                assert "expected one argument" not in err, argv
                assert f"argument {option}" in err or option in err, (argv, err)
                continue
            got = getattr(args, dest)
            got = got[-1] if isinstance(got, list) else got
            assert str(got) == value or float(got) == float(value), argv


def test_params_credits_an_overridden_value_to_the_file(tmp_path, capsys) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("[plant.contact]\npreload_n = 120.0\n")
    assert cli.main(["params", "--json"]) == 0
    published = {r["name"]: r for r in json.loads(capsys.readouterr().out)["parameters"]}
    assert cli.main(["params", "--json", "--params", str(path)]) == 0
    rows = {r["name"]: r for r in json.loads(capsys.readouterr().out)["parameters"]}
    assert rows["plant.contact.preload_n"]["value"] == 120.0
    assert rows["plant.contact.preload_n"]["source"] == f"--params {path}"
    assert published["plant.contact.preload_n"]["source"] != f"--params {path}"
    changed = [n for n in rows if rows[n]["source"] != published[n]["source"]]
    assert changed == ["plant.contact.preload_n"]
    assert cli.main(["params", "--params", str(path)]) == 0
    (line,) = [ln for ln in capsys.readouterr().out.splitlines() if "preload_n" in ln]
    assert line.endswith(f"--params {path}")


def test_bench_reports_progress_on_stderr_before_each_section(monkeypatch, capsys) -> None:
    from usmdrive.commands import bench_cmd

    err = io.StringIO()
    seen: dict[str, str] = {}

    def section(name: str):
        def run(_p, _file):
            seen[name] = err.getvalue()  # what the user had seen when it started
            return {f"{name}_figure": 1.0}

        return run

    monkeypatch.setattr(bench_cmd, "AVAILABLE", {n: section(n) for n in ("plant", "latency")})
    monkeypatch.setattr(sys, "stderr", err)
    assert cli.main(["bench", "--only", "plant", "latency", "--no-reference"]) == 0
    out = capsys.readouterr().out
    figures = json.loads(out)
    figures.pop("jit_compile_s", None)
    assert figures == {
        "cpu_count": os.cpu_count(),
        "jit": jit.enabled(),
        "plant_figure": 1.0,
        "latency_figure": 1.0,
    }
    assert out.count("\n") == 1  # the JSON object alone on stdout
    assert "[2/2] latency" in seen["latency"] and "[1/2] plant" in seen["plant"]
    assert "plant: done in" in seen["latency"]
    assert err.getvalue().count("\n") == 4
    monkeypatch.setattr(sys, "stderr", err := io.StringIO())
    assert cli.main(["bench", "--only", "plant", "--quiet", "--no-reference"]) == 0
    assert err.getvalue() == ""


def test_bench_reference_run_is_a_child_with_the_kernels_off(monkeypatch) -> None:
    from usmdrive.commands import bench_cmd

    calls: list[tuple[list[str], str | None]] = []

    def child(argv, env, **_kw):
        calls.append((argv, env.get(jit.ENV)))
        figures = {"plant_rtf": 2.0, "plant_steps": 7}
        return subprocess.CompletedProcess(argv, 0, stdout=json.dumps(figures), stderr="")

    monkeypatch.setattr(bench_cmd.subprocess, "run", child)
    assert bench_cmd.reference_figures("plant", "set.toml") == {"plant_rtf_reference": 2.0}
    (argv, switch), = calls
    assert switch == "0"
    assert argv[1:] == ["-m", "usmdrive", "bench", "--only", "plant", "--quiet",
                        "--no-reference", "--params", "set.toml"]

    def failing(argv, env, **_kw):
        return subprocess.CompletedProcess(argv, 2, stdout="", stderr="x\nusmdrive: error: no\n")

    monkeypatch.setattr(bench_cmd.subprocess, "run", failing)
    with pytest.raises(UsmdriveError, match="reference run of bench section plant failed"):
        bench_cmd.reference_figures("plant", None)


#: a differential sweep of 301 points (ideal drive): seconds, stopped after a few
SLOW_SWEEP = ["sweep", "freq", "--mode", "DIFF", "--drive", "ideal", "--freq", "46000:49000:10"]


def _interrupt_after(argv: list[str], points: int, cwd: Path) -> tuple[int, str]:
    """Run ``usmdrive argv``, press Ctrl-C once its progress bar shows ``points`` done;
    the exit status and stdout."""
    run = CliProcess(argv, cwd)
    count = re.compile(r"(\d+)/301")
    run.wait_for(lambda r: any(int(n) >= points for n in count.findall(r.stderr)))
    return run.stop(signal.SIGINT), run.stdout


def test_ctrl_c_during_a_sweep_prints_the_rows_computed(tmp_path, capsys) -> None:
    status, out = _interrupt_after(SLOW_SWEEP, 3, tmp_path)
    assert status == 130
    lines = out.splitlines()
    assert lines[0].split()[:2] == ["freq_hz", "torque_nm"]
    n = len(lines) - 1
    assert 3 <= n < 301
    # the same points computed uninterrupted: the same rows
    first = ",".join(str(46000 + 10 * k) for k in range(n))
    assert cli.main([*SLOW_SWEEP[:-1], first, "--quiet"]) == 0
    assert capsys.readouterr().out.splitlines() == lines


def test_ctrl_c_during_a_json_sweep_prints_a_complete_object(tmp_path) -> None:
    status, out = _interrupt_after([*SLOW_SWEEP, "--format", "json"], 2, tmp_path)
    assert status == 130
    result = json.loads(out)
    assert result["interrupted"] is True
    freqs = [r["freq_hz"] for r in result["rows"]]
    assert len(freqs) >= 2 and freqs == [46000.0 + 10 * k for k in range(len(freqs))]


def test_a_client_command_starts_without_the_numeric_stack() -> None:
    # Only the named command's module is imported: `usmdrive host` is a client and a
    # user runs it again and again; it must not load numba and scipy to parse its line.
    code = (
        "import sys\n"
        "from usmdrive import cli\n"
        "try:\n"
        "    cli.main(['host', '--help'])\n"
        "except SystemExit:\n"
        "    pass\n"
        "print('numba' in sys.modules, 'scipy' in sys.modules)\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60
    )
    assert "usage: usmdrive host" in done.stdout
    assert done.stdout.splitlines()[-1] == "False False"
