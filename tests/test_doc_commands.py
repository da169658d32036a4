"""Every ``usmdrive`` command line shown in README.md and docs/*.md runs as written.

The command lines are read from the files at test time: each line of a code block (an
indented or fenced block) that starts with ``usmdrive`` (or ``$ usmdrive``,
``.venv/bin/usmdrive``; ``\\`` continues a line, a trailing ``&`` runs it in the
background), and each inline code span ``usmdrive ...`` that has an option and no
placeholder (FILE, PORT, ``|``, ``[...]``: those are synopses, and a bare
``usmdrive NAME`` names a command). The lines after a ``$`` line are what that command
printed (its transcript); a ``> `` line in one is typed at the prompt.

Each runs through the real entry point, ``python -m usmdrive``, in a temporary directory
(relative output paths land there; an absolute ``/tmp/NAME`` is moved into it, so runs
never share a path), with stderr on a terminal as a user's is:

* run to the end and checked: ``params``, a ``sweep load|freq|phase`` of at most
  ``FULL_POINTS`` points (rows = points, the swept column as typed, the ``--plot`` PNG),
  ``host`` against the ``serve`` started before it (its replies equal the transcript's),
  and a ``serve --can socketcan:IFACE`` on a machine without IFACE (refused, exit 2);
* started, then stopped as a user would (Ctrl-C, exit 130; a server by SIGTERM, exit
  0) once they have shown that they parsed the line and began the work: a longer sweep
  once its progress bar counts a point (the rows computed are printed), ``sweep grid``
  once its results file has its header, ``report`` once its progress bar shows,
  ``bench`` once it announces its first section, ``serve`` once its ports are on stdout
  (and are ptys, or the ``--link``).
"""

from __future__ import annotations

import json
import os
import re
import shlex
import signal
import time
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.cli_process import CliProcess
from tests.processes import running
from usmdrive.sweep import parse_values

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: a sweep of at most this many points runs to the end (a few seconds)
FULL_POINTS = 6
#: how long what a command started may take to end after it, s (pool workers watch
#: their parent at intervals)
LEFT_RUNNING_S = 10.0
#: words of a synopsis that stand for a value the reader supplies
PLACEHOLDERS = {
    "FILE",
    "DIR",
    "PORT",
    "SPEC",
    "PATH",
    "M",
    "HZ",
    "DEG",
    "VPP",
    "NM",
    "S",
    "W",
    "RPM",
    "N",
    "CH",
    "IFACE",
    "ADDR",
    "ADDRESS",
    "R",
    "RANGE",
    "TICKS",
    "NAME",
}
#: swept kind of 'sweep' -> (option, column)
SWEPT = {
    "load": ("--torque", "torque_nm"),
    "freq": ("--freq", "freq_hz"),
    "phase": ("--phase", "phase_deg"),
}


@dataclass(frozen=True)
class DocCommand:
    """One command line of the docs.

    Attributes
    ----------
    where : str
        ``file:line`` of the line.
    argv : tuple of str
        The arguments after ``usmdrive``.
    background : bool
        Shown with a trailing ``&``: the block's later commands run while it does.
    transcript : tuple of str
        The lines shown after it (input typed at ``> `` and its output).
    """

    where: str
    argv: tuple[str, ...]
    background: bool = False
    transcript: tuple[str, ...] = ()


def _command_text(line: str) -> str | None:
    """The ``usmdrive ...`` part of a shell line, or None when it is not one."""
    text = line.strip().removeprefix("$ ").strip()
    for prefix in (".venv/bin/usmdrive ", "usmdrive "):
        if text.startswith(prefix):
            return text[len(prefix) :]
    return None


def _blocks(text: str) -> list[list[tuple[int, str]]]:
    """Code blocks (fenced or indented by four spaces), as (line number, line) lists."""
    blocks: list[list[tuple[int, str]]] = []
    current: list[tuple[int, str]] | None = None
    fenced = False
    previous_blank = True
    for number, line in enumerate(text.splitlines(), start=1):
        if line.lstrip().startswith("```"):
            if fenced:
                blocks.append(current or [])
                current, fenced = None, False
            else:
                current, fenced = [], True
            continue
        if fenced:
            current.append((number, line))  # type: ignore[union-attr]
        elif line.startswith("    ") and (previous_blank or current is not None):
            if current is None:
                current = []
            current.append((number, line[4:]))
        elif current is not None and line.strip():
            blocks.append(current)
            current = None
        previous_blank = not line.strip()
    if current:
        blocks.append(current)
    return blocks


def _block_commands(path: Path, block: list[tuple[int, str]]) -> list[DocCommand]:
    commands: list[DocCommand] = []
    i = 0
    while i < len(block):
        number, line = block[i]
        shell = line.strip()
        while shell.endswith("\\") and i + 1 < len(block):  # a continued line
            i += 1
            shell = shell[:-1].rstrip() + " " + block[i][1].strip()
        i += 1
        text = _command_text(shell)
        if text is None:
            continue
        transcript: list[str] = []
        if shell.startswith("$ "):
            while i < len(block) and not block[i][1].strip().startswith("$ "):
                if block[i][1].strip():
                    transcript.append(block[i][1].strip())
                i += 1
        background = text.endswith("&")
        argv = tuple(shlex.split(text.removesuffix("&")))
        commands.append(DocCommand(f"{path.name}:{number}", argv, background, tuple(transcript)))
    return commands


def _is_command_line(text: str) -> bool:
    """An inline span that is a whole command line, not a synopsis or a command's name."""
    if any(mark in text for mark in ("|", "[", "...", "…")):
        return False
    words = text.split()[1:]
    if not any(w.startswith("--") for w in words):
        return False
    values = [part for w in words for part in w.split("=")]
    return not any(v.split(".")[0] in PLACEHOLDERS for v in values)


def doc_commands() -> list[list[DocCommand]]:
    """Every command line of the docs, grouped: a background command with the block's
    commands after it; identical lines once (where first shown)."""
    groups: list[list[DocCommand]] = []
    seen: set[tuple[str, ...]] = set()

    def add(group: list[DocCommand]) -> None:
        key = tuple(a for c in group for a in (*c.argv, "&&"))
        if group and key not in seen:
            seen.add(key)
            groups.append(group)

    for path in DOCS:
        text = path.read_text(encoding="utf-8")
        for block in _blocks(text):
            group: list[DocCommand] = []
            for command in _block_commands(path, block):
                if group and group[0].background:
                    group.append(command)
                else:
                    add(group)
                    group = [command]
            add(group)
        for match in re.finditer(r"`(usmdrive [^`]+)`", text):
            span = " ".join(match.group(1).split())
            if _is_command_line(span):
                number = text.count("\n", 0, match.start()) + 1
                add([DocCommand(f"{path.name}:{number}", tuple(shlex.split(span)[1:]))])
    return groups


def _local(argv: tuple[str, ...], tmp: Path) -> list[str]:
    """The arguments with each absolute /tmp path moved into ``tmp``."""
    return [str(tmp / a.removeprefix("/tmp/")) if a.startswith("/tmp/") else a for a in argv]


def _option(argv: list[str], name: str) -> str | None:
    for k, arg in enumerate(argv):
        if arg == name and k + 1 < len(argv):
            return argv[k + 1]
        if arg.startswith(name + "="):
            return arg.split("=", 1)[1]
    return None


def _check_rows(argv: list[str], out: str, complete: bool) -> None:
    """Rows of a sweep's table or JSON: the swept column as typed, in order."""
    kind = argv[1]
    option, column = SWEPT[kind]
    values = parse_values(_option(argv, option), option)
    assert out.strip(), "no rows printed"
    if _option(argv, "--format") == "json":
        rows = json.loads(out)["rows"]
        got = [r[column] for r in rows]
    else:
        lines = out.splitlines()
        assert lines[0].split()[0] == column, out
        got = [float(ln.split()[0]) for ln in lines[1:]]
    assert got, out
    if complete:
        assert got == values
    else:
        assert got == values[: len(got)]


def _run_sweep(argv: list[str], tmp: Path) -> None:
    kind = argv[1]
    if kind == "grid":
        out = tmp / _option(argv, "--out")
        run = CliProcess(argv, tmp)
        run.wait_for(lambda _r: out.exists() and out.read_text().count("\n") >= 2)
        assert run.stop(signal.SIGINT) == 130, run.stderr
        assert "(--resume continues)" in run.stderr
        return
    option, _ = SWEPT[kind]
    points = len(parse_values(_option(argv, option), option))
    run = CliProcess(argv, tmp)
    if points <= FULL_POINTS:
        assert run.finish() == 0, run.stderr
        _check_rows(argv, run.stdout, complete=True)
        plot = _option(argv, "--plot")
        if plot is not None:
            assert (tmp / plot).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        return
    run.wait_for(lambda r: re.search(rf"\b[1-9]\d*/{points}\b", r.stderr) is not None)
    assert run.stop(signal.SIGINT) == 130, run.stderr
    _check_rows(argv, run.stdout, complete=False)


def _check_ports(serve: CliProcess, argv: list[str], shown: tuple[str, ...], tmp: Path) -> None:
    ports = 2 if _option(argv, "--can") == "slcan" else 1
    serve.wait_for(lambda r: r.stdout.count("\n") >= ports, timeout_s=60)
    lines = serve.stdout.splitlines()[:ports]
    for line in lines:
        assert re.fullmatch(r"/dev/pts/\d+", line) and os.path.exists(line), lines
    if shown:  # the transcript shows the same lines, in the same form
        assert len(shown) == ports and all(re.fullmatch(r"/dev/pts/\d+", s) for s in shown)
    link = _option(argv, "--link")
    if link is not None:
        assert os.path.realpath(link) == lines[0]


def _run_serve(command: DocCommand, argv: list[str], tmp: Path, rest: list[DocCommand]) -> None:
    can = _option(argv, "--can") or ""
    if can.startswith("socketcan:") and not os.path.exists(f"/sys/class/net/{can[10:]}"):
        run = CliProcess(argv, tmp)  # no such interface here: the documented refusal
        assert run.finish() == 2
        assert run.stderr.count("\n") == 1 and can[10:] in run.stderr, run.stderr
        return
    serve = CliProcess(argv, tmp)
    try:
        _check_ports(serve, argv, () if command.background else command.transcript, tmp)
        for later in rest:
            _run_one(later, tmp)
    finally:
        status = serve.stop(signal.SIGTERM)
    assert status == 0 and "Traceback" not in serve.stderr, serve.stderr


def _run_host(command: DocCommand, argv: list[str], tmp: Path) -> None:
    typed = [t[2:] for t in command.transcript if t.startswith("> ")]
    replies = [t for t in command.transcript if not t.startswith("> ")]
    run = CliProcess(argv, tmp, stdin="".join(f"{t}\n" for t in typed))
    assert run.finish() == 0, run.stderr
    assert run.stdout.splitlines() == replies, run.stderr


def _run_one(command: DocCommand, tmp: Path, rest: list[DocCommand] = ()) -> None:
    argv = _local(command.argv, tmp)
    name = argv[0]
    if name == "serve":
        _run_serve(command, argv, tmp, list(rest))
        return
    assert not rest, f"{command.where}: only a server runs in the background here"
    if name == "host":
        _run_host(command, argv, tmp)
    elif name == "params":
        run = CliProcess(argv, tmp)
        assert run.finish() == 0, run.stderr
        assert "plant.contact.preload_n" in run.stdout
    elif name == "sweep":
        _run_sweep(argv, tmp)
    elif name == "report":
        run = CliProcess(argv, tmp)
        run.wait_for(lambda r: "report" in r.stderr)  # its progress bar
        assert run.stop(signal.SIGINT) == 130, run.stderr
        assert (tmp / argv[1]).is_dir()
    elif name == "bench":
        run = CliProcess(argv, tmp)
        first = (_option(argv, "--only") or "plant").split()[0]
        run.wait_for(lambda r: f"] {first}:" in r.stderr)
        # 130, or death by SIGINT after the interrupt was reported (seen once under load
        # in the sweep section, cause not found); a shell reports both as 130
        assert run.stop(signal.SIGINT) in (130, -signal.SIGINT), run.stderr
        assert "usmdrive: interrupted" in run.stderr
        assert run.stdout == ""
    elif name == "scope":
        run = CliProcess(argv, tmp)
        assert run.finish() == 0, run.stderr
        out = tmp / _option(argv, "--out")
        header = (out / "waveforms.csv").read_text().split("\n", 1)[0]
        assert header.startswith("t_s,"), header
        assert (out / "gates.vcd").read_text().startswith("$comment")
    else:
        pytest.fail(f"{command.where}: no check for 'usmdrive {name}' yet: add one")


GROUPS = doc_commands()


def test_the_docs_show_the_commands_expected() -> None:
    """The extraction finds the README's examples (a wrong parser would find nothing)."""
    lines = {" ".join(c.argv) for group in GROUPS for c in group}
    assert "sweep phase --mode DUAL --phase -180:180:15 --format json" in lines
    assert "host /tmp/usm" in lines and "report out/" in lines
    grid = [ln for ln in lines if ln.startswith("sweep grid")]
    assert grid and grid[0].endswith("--out dual.csv --executor pool")  # a continued line
    assert len(GROUPS) >= 12


def _left_running(cwd: Path) -> list[tuple[int, str]]:
    """Processes still running in ``cwd`` (every command here runs there, and so do the
    servers and workers it starts)."""
    return running(lambda proc: Path(os.readlink(proc / "cwd")) == cwd)


@pytest.mark.parametrize("group", GROUPS, ids=[g[0].where for g in GROUPS])
def test_doc_command_runs_as_written(group: list[DocCommand], tmp_path) -> None:
    _run_one(group[0], tmp_path, group[1:])
    # Nothing a command started outlives it: a bench stopped as its latency section
    # started once left a real-clock server ticking for an hour.
    deadline = time.monotonic() + LEFT_RUNNING_S
    while (left := _left_running(tmp_path.resolve())) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not left, left
