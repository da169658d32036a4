"""Bad ``--params`` and ``--scenario`` files through the real command line.

Each gets the README's promise: one line on stderr, exit status 2, no traceback, and
start-up never waits on the file (a FIFO with no writer).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from usmdrive import cli

MAX_FILE_BYTES = 1 << 20

#: a start-up that waits on its file instead of refusing it shows as this timeout, s
TIMEOUT_S = 60.0

DIGITS_400 = "9" * 400

PARAMS_TEXT = {
    "float_400_digits": f"[plant.contact]\npreload_n = {DIGITS_400}\n",
    "int_400_digits": f"[plant.contact]\nwave_number = {DIGITS_400}\n",
    "negative_400_digits": f"[plant.contact]\npreload_n = -{DIGITS_400}\n",
    "int_5000_digits": "[plant.contact]\npreload_n = " + "9" * 5000 + "\n",
    "array_3000_deep": "[plant.contact]\npreload_n = " + "[" * 3000 + "]" * 3000 + "\n",
    "table_3000_deep": "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
    "array_300_deep": "[plant.contact]\npreload_n = " + "[" * 300 + "]" * 300 + "\n",
}

SCENARIO_TEXT = {
    "time_400_digits": f"[[load]]\nt = {DIGITS_400}\ntorque_nm = 0.1\n",
    "offset_400_digits": f"[start]\nresonance_offset_hz = -{DIGITS_400}\n",
    "torque_3000_deep": "[[load]]\nt = 0\ntorque_nm = " + "[" * 3000 + "]" * 3000 + "\n",
}


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "usmdrive", *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        cwd=cwd,
        stdin=subprocess.DEVNULL,
    )


def _assert_refused(proc: subprocess.CompletedProcess[str], fragment: str) -> None:
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert "Traceback" not in proc.stderr, proc.stderr[-2000:]
    lines = proc.stderr.splitlines()
    assert len(lines) == 1, proc.stderr[-2000:]
    assert lines[0].startswith("usmdrive: error: "), lines[0]
    assert fragment in lines[0], lines[0]
    assert len(lines[0]) < 300, lines[0]


@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("float_400_digits", "plant.contact.preload_n: out of range"),
        ("int_400_digits", "plant.contact.wave_number: out of range"),
        ("int_5000_digits", "not valid TOML"),
        ("array_3000_deep", "nested too deeply"),
        ("table_3000_deep", "nested too deeply"),
    ],
)
def test_a_bad_params_file_is_one_line_and_exit_2(tmp_path: Path, name: str, fragment: str) -> None:
    path = tmp_path / f"{name}.toml"
    text = PARAMS_TEXT[name]
    path.write_text(text, encoding="utf-8")
    _assert_refused(_run(["params", "--params", str(path)], tmp_path), fragment)


@pytest.mark.parametrize(
    ("name", "fragment"),
    [
        ("time_400_digits", "load[0].t: out of range"),
        ("offset_400_digits", "start.resonance_offset_hz: out of range"),
        ("torque_3000_deep", "nested too deeply"),
    ],
)
def test_a_bad_scenario_file_is_one_line_and_exit_2(
    tmp_path: Path, name: str, fragment: str
) -> None:
    path = tmp_path / f"{name}.toml"
    path.write_text(SCENARIO_TEXT[name], encoding="utf-8")
    proc = _run(["serve", "--clock", "virtual", "--scenario", str(path)], tmp_path)
    _assert_refused(proc, fragment)
    assert proc.stdout == ""  # no port was announced


@pytest.mark.parametrize("option", ["--params", "--scenario"])
def test_a_fifo_is_refused_without_waiting_for_a_writer(tmp_path: Path, option: str) -> None:
    fifo = tmp_path / "settings.toml"
    os.mkfifo(fifo)
    proc = _run(["serve", "--clock", "virtual", option, str(fifo)], tmp_path)
    _assert_refused(proc, "is a FIFO, not a")
    assert proc.stdout == ""


@pytest.mark.parametrize(
    ("make", "fragment"),
    [
        ("directory", "is a directory, not a parameter file"),
        ("device", "is a character device, not a parameter file"),
    ],
)
def test_other_non_regular_or_oversized_params_are_refused(
    tmp_path: Path, make: str, fragment: str
) -> None:
    if make == "directory":
        path = tmp_path / "params.toml"
        path.mkdir()
    else:
        path = Path("/dev/zero")  # read without end: only a refusal ends
    _assert_refused(_run(["params", "--params", str(path)], tmp_path), fragment)


# The same refusals in process (cheaper than a process each), through cli.main.
@pytest.mark.parametrize(
    ("content", "fragment"),
    [
        (f"[plant.contact]\npreload_n = -{DIGITS_400}\n".encode(), "out of range"),
        (f"[plant.contact]\npreload_n = {DIGITS_400}.0\n".encode(), "must be a finite number"),
        (b"[plant.contact]\npreload_n = " + b"[" * 300 + b"]" * 300, "expected a number, got"),
        (b"[plant.contact]\npreload_n = 1.0 # \xff\xfe\n", "not UTF-8"),
        (b"# " + b"x" * MAX_FILE_BYTES + b"\n", f"larger than {MAX_FILE_BYTES} bytes"),
        (b"[[plant]]\n" * 5, "plant: expected a table"),
    ],
)
def test_cli_main_refuses_in_one_short_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], content: bytes, fragment: str
) -> None:
    path = tmp_path / "params.toml"
    path.write_bytes(content)
    assert cli.main(["params", "--params", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith("usmdrive: error: "), err[:500]
    assert fragment in err
    assert len(err) < 300


def test_a_good_params_file_still_loads(tmp_path: Path) -> None:
    path = tmp_path / "ok.toml"
    path.write_text("[plant.contact]\npreload_n = 120.0\n", encoding="utf-8")
    proc = _run(["params", "--params", str(path), "--json"], tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "120.0" in proc.stdout
