"""Numbers converted exactly: NR1 rounding in decimal, no negative zero, no subnormal set point.

The live check drives ``usmdrive serve --clock virtual`` with pyserial and reads serve's
stderr: a subnormal ``VOLT`` reached the engine and numpy warned (overflow in divide).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import serial

from usmdrive.protocol import Command, ScpiError, parse_line
from usmdrive.protocol.arguments import NumericParam
from usmdrive.protocol.commands import COMMAND_TABLE
from usmdrive.testing.plugin import stop_process


def _value(line: str) -> float | int:
    (item,) = parse_line(line)
    assert isinstance(item, Command), item
    return item.args[0]


def _code(line: str) -> int:
    (item,) = parse_line(line)
    assert isinstance(item, ScpiError), item
    return item.code


@pytest.mark.parametrize(
    ("text", "mask"),
    [
        ("255.49999999999999999", 255),  # 255.5 as a float: it was -222
        ("255.4999999999999999999999999999999999999999", 255),  # beyond 28 digits too
        ("31.5", 32),  # half up, as PROTOCOL.md 4.4 says
        ("0.5", 1),
        ("-0.5", 0),  # half up: towards +infinity
        ("254.50000000000000001", 255),
        ("1e-999999999", 0),
        ("#HFF", 255),
    ],
)
def test_integer_data_is_rounded_in_decimal(text: str, mask: int) -> None:
    assert _value(f"*ESE {text}") == mask
    assert isinstance(_value(f"*SRE {text}"), int)


@pytest.mark.parametrize(
    "text", ["255.5", "2.555E2", "-0.51", "1e999999999", "-1e999999999", "256"]
)
def test_integer_data_outside_the_range_is_222(text: str) -> None:
    assert _code(f"*ESE {text}") == -222


@pytest.mark.parametrize(
    "line",
    [
        "VOLT -0",
        "VOLT -0.0 MV",
        "LOAD:TORQ -0",
        "LOAD:TORQ -0e5 MNM",
        "PHAS -0",
        "OUTP:RAMP -0 MS",
        "PHAS -1e-300",
    ],
)
def test_negative_zero_is_plain_zero(line: str) -> None:
    value = _value(line)
    assert value == 0.0
    assert math.copysign(1.0, value) == 1.0


@pytest.mark.parametrize("text", ["1e-320", "5e-324", "1e-308", "7e-14", "1e-999999999 KV"])
def test_a_voltage_below_the_settings_resolution_is_zero(text: str) -> None:
    assert _value(f"VOLT {text}") == 0.0


def test_values_at_the_resolution_and_above_are_kept() -> None:
    assert _value("VOLT 1e-13") == 1e-13
    assert _value("VOLT 0.0001 MV") == pytest.approx(1e-7, rel=1e-15)
    assert _value("SYST:STEP 0.0001 US") == pytest.approx(1e-10, rel=1e-15)


def test_every_setting_resolves_below_its_smallest_wire_step() -> None:
    # The strategies (and hosts) write at most 12 decimals in the smallest unit
    # (1e-12 US = 1e-18 s); the resolution must not eat such values where 0 is outside.
    for spec in COMMAND_TABLE:
        if isinstance(spec.param, NumericParam) and not spec.param.integer:
            assert spec.param.resolution <= 1e-13 * max(abs(spec.param.low), abs(spec.param.high))


def test_a_step_below_the_resolution_is_zero_and_refused() -> None:
    assert _code("SYST:STEP 1e-20") == -222  # (0, 60] s: 0 is out


def test_live_readbacks_and_no_warning_on_stderr(tmp_path: Path) -> None:
    stderr_path = tmp_path / "serve-stderr.txt"
    with stderr_path.open("w") as stderr:
        proc = subprocess.Popen(
            [sys.executable, "-m", "usmdrive", "serve", "--clock", "virtual"],
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            cwd=tmp_path,
        )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path, stderr_path.read_text()
        with serial.Serial(path, 115200, timeout=30) as host:

            def query(line: str) -> str:
                host.write(line.encode("ascii") + b"\r\n")
                reply = host.readline()
                assert reply.endswith(b"\n"), (line, reply)
                return reply.decode("ascii").rstrip("\n")

            assert query("*ESE 255.49999999999999999;*ESE?") == "255"
            assert query("VOLT -0;:VOLT?") == "0.0"
            assert query("LOAD:TORQ -0;:LOAD:TORQ?") == "0.0"
            assert query("VOLT 1e-320;:OUTP ON;:SYST:STEP 0.05;:VOLT?") == "0.0"
            assert query("VOLT 1e-308;:SYST:STEP 0.05;:VOLT?") == "0.0"
            assert query("SYST:ERR?") == '0,"No error"'
    finally:
        stop_process(proc, 20.0)
    err = stderr_path.read_text()
    assert "Warning" not in err, err
    assert proc.returncode == 0, err
