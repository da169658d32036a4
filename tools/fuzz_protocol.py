#!/usr/bin/env python3
"""Coverage-guided fuzzing of the SCPI protocol layer with atheris (libFuzzer).

Five targets, chosen per input by its first byte (or fixed with ``--target``):

``framer``
    The bytes framed whole and in pieces (cut where the second byte's generator
    says): the frames must be the same and the held buffer bounded.
``parser``
    The bytes as text through the lexer and parser: no exception, only commands and
    SCPI errors come out.
``interpreter``
    The bytes fed whole and in pieces to two interpreters, each in front of its own
    real engine (virtual clock): the same replies, the same error queue, replies that
    are printable ASCII lines, the buffer and the queue within their bounds.
    ``SYST:STEP`` is capped at :data:`MAX_STEP_S` so one input cannot run for
    minutes of simulated time (everything else reaches the firmware unchanged).
``control``
    The bytes as a ``--control`` port's input, fed whole (line by line) and in pieces
    to two control interpreters, each over its own engine's faults: the same replies,
    error queue and active faults; printable reply lines; a bounded queue; and every
    line of one command that pushes an error changes no fault and logs nothing.
``slcan``
    The bytes as an SLCAN host's input to the adapter of ``serve --can slcan`` with
    the CAN bench behind it, fed whole (command by command) and in pieces: the same
    replies, adapter state, bench counters and brake; exactly one well-formed reply
    per CR; and a refused command (BEL) changes nothing.

Any exception or broken property is a crash: libFuzzer stops and writes the input to
``--crash-dir`` (``crash-<sha1>``; ``timeout-<sha1>`` for an input that runs longer
than ``--timeout``). A firmware failure the interpreter caught (error 100 on the
queue) is a *finding*: counted, its input saved as ``firmware-<sha1>``, the run goes
on (``--strict-firmware`` makes it a crash).

The corpus is seeded with lines drawn from :mod:`usmdrive.testing.strategies`.
``--coverage`` replays the corpus under coverage.py and prints line and branch
coverage of ``usmdrive.protocol``. Without atheris (``pip install atheris``; Linux
wheels) the same targets run under Hypothesis instead, labelled ``hypothesis-fallback``.

Examples::

    tools/fuzz_protocol.py --max-seconds 60 --coverage
    tools/fuzz_protocol.py --runs 100000 --corpus fuzz/corpus --crash-dir fuzz/crashes
    tools/fuzz_protocol.py --replay fuzz/crashes/crash-0123abcd   # re-run one input

The summary is one JSON object on stdout; libFuzzer's own log goes to stderr.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import hashlib
import itertools
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # imported at run time only once coverage measures (see --coverage)
    from cantools.database.can import Database

    from usmdrive.params import Params

#: the longest simulated time one SYST:STEP of a fuzz input may advance, s
MAX_STEP_S = 0.05
#: error code of a firmware failure caught by the interpreter
FIRMWARE_ERROR = 100
#: the fuzz targets, in the order of the selector byte
TARGETS = ("framer", "parser", "interpreter", "control", "slcan")
#: seed inputs drawn from the Hypothesis strategies
SEED_COUNT = 200
#: inputs of the Hypothesis fallback kept in the corpus at most
FALLBACK_CORPUS_LIMIT = 20000
#: firmware findings reported on stderr in full (the rest are only counted)
REPORTED_FINDINGS = 5


class BrokenPropertyError(AssertionError):
    """A broken property: the fuzzer's crash."""


class FirmwareFailureError(Exception):
    """The firmware failed on an input (error 100 on the queue)."""


class Harness:
    """The fuzz targets over one input each, with counters for the summary.

    Parameters
    ----------
    target : str or None
        One of :data:`TARGETS`, or None: the input's first byte chooses.
    finding_dir : Path or None
        Where firmware findings are saved (None: not saved).
    strict_firmware : bool
        Raise on a firmware finding instead of counting it.
    """

    def __init__(
        self, target: str | None, finding_dir: Path | None = None, strict_firmware: bool = False
    ) -> None:
        # Imported here so that --coverage can start measuring before they load.
        from usmdrive import params
        from usmdrive.protocol import Interpreter
        from usmdrive.protocol.framer import MAX_LINE, decode_all
        from usmdrive.protocol.parser import parse_line
        from usmdrive.sim import ClockKind, Engine

        self._params = params.load()
        self._interpreter_type = Interpreter
        self._engine = Engine
        self._virtual = ClockKind.VIRTUAL
        self._decode_all = decode_all
        self._parse_line = parse_line
        self._max_line = MAX_LINE
        self.target = target
        self.finding_dir = finding_dir
        self.strict_firmware = strict_firmware
        self.runs = 0
        self.findings = 0
        #: the replies of the last interpreter input (for --replay and tests)
        self.last_replies = b""
        self._targets: dict[str, Callable[[bytes], None]] = {
            "framer": self._framer,
            "parser": self._parser,
            "interpreter": self._interpreter,
            "control": lambda body: fuzz_control_port(self._params, *self._pieces(body)),
            "slcan": lambda body: fuzz_slcan(self._params, *self._pieces(body)),
        }

    # ------------------------------------------------------------ inputs
    def __call__(self, data: bytes) -> None:
        """Run one input (the libFuzzer entry point)."""
        self.runs += 1
        if self.target is None:
            if not data:
                return
            name, body = TARGETS[data[0] % len(TARGETS)], data[1:]
        else:
            name, body = self.target, data
        try:
            self._targets[name](body)
        except FirmwareFailureError:
            self.findings += 1
            self._save_finding(data)
            if self.strict_firmware:
                raise

    @staticmethod
    def _pieces(body: bytes) -> tuple[bytes, list[bytes]]:
        """Split off the chunking byte; cut the rest where its generator says."""
        import numpy as np

        if not body:
            return b"", []
        rng = np.random.default_rng(body[0])
        data = body[1:]
        cuts = sorted(int(c) for c in rng.integers(0, len(data) + 1, size=rng.integers(0, 12)))
        edges = [0, *cuts, len(data)]
        return data, [data[a:b] for a, b in itertools.pairwise(edges)]

    # ------------------------------------------------------------ targets
    def _framer(self, body: bytes) -> None:
        data, pieces = self._pieces(body)

        def frames(parts: Iterable[bytes]) -> list:
            buf = bytearray()
            out = []
            for part in parts:
                buf += part
                used, got = self._decode_all(buf)
                del buf[:used]
                if len(buf) > self._max_line + 2 and b"\n" in buf:
                    raise BrokenPropertyError(f"framer left a complete line in {len(buf)} bytes")
                out.extend(got)
            return out

        if frames(pieces) != frames([data]):
            raise BrokenPropertyError("framing depends on the chunking")

    def _parser(self, body: bytes) -> None:
        from usmdrive.protocol import Command, ScpiError

        text = body.decode("latin-1")
        for item in self._parse_line(text):
            if not isinstance(item, Command | ScpiError):
                raise BrokenPropertyError(f"parser returned {item!r}")

    def _interpreter_run(self, pieces: list[bytes]) -> tuple[bytes, list, int, int]:
        from usmdrive.protocol import Command, CommandId

        engine = self._engine(self._params, self._virtual)
        firmware = engine.firmware

        class Capped:
            """The firmware, with SYST:STEP capped at MAX_STEP_S."""

            def execute(self, command: Command) -> object | None:
                if command.id is CommandId.SYST_STEP and float(command.args[0]) > MAX_STEP_S:
                    command = Command(command.id, command.query, (MAX_STEP_S,))
                return firmware.execute(command)

            def device_errors(self) -> list[tuple[int, str]]:
                return firmware.device_errors()

        interp = self._interpreter_type(Capped())
        replies = bytearray()
        for piece in pieces:
            replies += interp.feed(piece)
            if interp.buffered > self._max_line + 2:
                raise BrokenPropertyError(f"interpreter holds {interp.buffered} bytes")
        errors = interp.error_queue.pop_all()
        return bytes(replies), errors, interp.status.esr, len(errors)

    def _interpreter(self, body: bytes) -> None:
        import warnings

        data, pieces = self._pieces(body)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            whole = self._interpreter_run([data])
            chunked = self._interpreter_run(pieces)
        if whole != chunked:
            raise BrokenPropertyError("the interpreter's result depends on the chunking")
        replies, errors, _, count = whole
        self.last_replies = replies
        if replies and not replies.endswith(b"\n"):
            raise BrokenPropertyError("a reply is not ended by LF")
        # IEEE 488.2 8.4: at most one response message per line; a line ends at an LF
        # or a CR, so there are never more messages than those.
        if replies.count(b"\n") > data.count(b"\n") + data.count(b"\r"):
            raise BrokenPropertyError("more response messages than lines")
        if replies.replace(b"\n", b"").translate(None, bytes(range(0x20, 0x7F))):
            raise BrokenPropertyError(f"a reply is not printable ASCII: {replies[:80]!r}")
        if count > 16:
            raise BrokenPropertyError(f"error queue holds {count} entries")
        if any(code == FIRMWARE_ERROR for code, _ in errors):
            raise FirmwareFailureError(data)

    def _save_finding(self, data: bytes) -> None:
        if self.findings <= REPORTED_FINDINGS:
            sys.stderr.write(f"fuzz_protocol: firmware finding (error 100) on {data!r}\n")
        if self.finding_dir is not None:
            name = "firmware-" + hashlib.sha1(data).hexdigest()
            (self.finding_dir / name).write_bytes(data)


# ------------------------------------------------- control port and SLCAN
#: most entries either error queue holds
QUEUE_SIZE = 16


def _printable_lines(replies: bytes, end: bytes) -> None:
    if replies and not replies.endswith(end):
        raise BrokenPropertyError(f"a reply is not ended by {end!r}: {replies[-40:]!r}")
    if replies.replace(end, b"").translate(None, bytes(range(0x20, 0x7F))):
        raise BrokenPropertyError(f"a reply is not printable ASCII: {replies[:80]!r}")


def _commands_of_line(line: bytes) -> int:
    """How many commands the control port makes of one line (a trailing ``;`` ends none)."""
    units = line.rstrip(b"\r\n").split(b";")
    if not units[-1].strip():
        units.pop()
    return len(units)


def _control_run(params: Params, pieces: list[bytes], *, per_line: bool) -> tuple:
    """A control interpreter over a fresh engine's faults, fed ``pieces``.

    With ``per_line``, each piece is one line: one that holds a single command and
    pushes an error must leave the active faults and the change log as they were.
    """
    from usmdrive.faults.control import ControlInterpreter
    from usmdrive.sim import ClockKind, Engine

    engine = Engine(params, ClockKind.VIRTUAL)
    changes: list[str] = []
    control = ControlInterpreter(engine.faults, engine.time, on_change=changes.append)
    queue = control.error_queue
    pushes = 0
    push = queue.push

    def counted(code: int, text: str | None = None) -> None:
        nonlocal pushes
        pushes += 1
        push(code, text)

    queue.push = counted  # type: ignore[method-assign]
    replies = bytearray()
    for piece in pieces:
        before = (engine.faults.active(), len(changes), pushes)
        replies += control.feed(piece)
        single = per_line and _commands_of_line(piece) <= 1
        if single and pushes > before[2] and (engine.faults.active(), len(changes)) != before[:2]:
            raise BrokenPropertyError(f"a refused control line changed the faults: {piece!r}")
        if len(queue) > QUEUE_SIZE:
            raise BrokenPropertyError(f"control error queue holds {len(queue)} entries")
    faults = tuple(f.describe() for f in engine.faults.active())
    return bytes(replies), queue.pop_all(), faults, tuple(changes)


def fuzz_control_port(params: Params, data: bytes, pieces: list[bytes]) -> bytes:
    """The ``control`` target: whole (line by line) against ``pieces``; returns the replies."""
    # A line ends at LF, CR LF or a lone CR (the framer's rule, PROTOCOL.md 1).
    lines = re.findall(rb"[^\r\n]*(?:\r\n|\r|\n)|[^\r\n]+$", data)
    whole = _control_run(params, lines, per_line=True)
    if whole != _control_run(params, pieces, per_line=False):
        raise BrokenPropertyError("the control port's result depends on the chunking")
    _printable_lines(whole[0], b"\n")
    return whole[0]


#: one SLCAN reply: done, refused, a frame sent, or the V, N and F answers
_SLCAN_REPLY = re.compile(rb"\r|\a|[zZ]\r|V[0-9]{4}\r|N[0-9A-Za-z]{4}\r|F[0-9A-F]{2}\r")


@functools.cache
def _can_database() -> Database:
    """The bench's DBC, parsed once (cantools takes tens of milliseconds)."""
    from usmdrive.bench.can.messages import load_database

    return load_database()


def _slcan_run(params: Params, pieces: list[bytes], *, per_command: bool) -> tuple:
    """The SLCAN adapter as ``serve --can slcan`` wires it (bench behind), fed ``pieces``.

    With ``per_command``, each piece is one command (up to its CR): it must get exactly
    one well-formed reply, and a refusal (BEL) must change nothing.
    """
    from usmdrive.bench.can.attach import SlcanPort
    from usmdrive.bench.can.node import CanBench
    from usmdrive.bench.can.slcan import ERROR, SlcanAdapter, SlcanBus
    from usmdrive.sim import ClockKind, Engine

    engine = Engine(params, ClockKind.VIRTUAL)
    adapter = SlcanAdapter(clock=lambda: engine.time_s)
    port = SlcanPort(adapter)
    to_host = bytearray()
    port.bench = CanBench(engine, SlcanBus(adapter, to_host.extend), database=_can_database())

    def state() -> tuple:
        return (
            adapter.is_open,
            adapter.listen_only,
            adapter.timestamps,
            adapter.bitrate,
            adapter.btr,
            adapter._flags,
            len(adapter.inbox),
            dataclasses.astuple(port.bench.counters),
            engine.bench.brake_nm,
            engine.firmware.settings,
        )

    replies = bytearray()
    for piece in pieces:
        before = state()
        reply = port.feed(piece)
        if per_command and piece.endswith(b"\r"):
            if not _SLCAN_REPLY.fullmatch(reply):
                raise BrokenPropertyError(f"SLCAN reply {reply!r} to {piece!r}")
            if reply == ERROR and state() != before:
                raise BrokenPropertyError(f"a refused SLCAN command changed state: {piece!r}")
        replies += reply
    if adapter.is_open:  # the bench's broadcasts (10 ms and slower) reach the host
        engine.step(0.011)
    port.bench.close()
    _printable_lines(bytes(to_host), b"\r")
    return bytes(replies), bytes(to_host), state()


def fuzz_slcan(params: Params, data: bytes, pieces: list[bytes]) -> bytes:
    """The ``slcan`` target: whole (command by command) against ``pieces``; the replies."""
    commands = re.findall(rb"[^\r]*\r|[^\r]+$", data)
    whole = _slcan_run(params, commands, per_command=True)
    if whole != _slcan_run(params, pieces, per_command=False):
        raise BrokenPropertyError("the SLCAN adapter's result depends on the chunking")
    return whole[0]


#: SLCAN commands for the seeds: every command, well formed and not
SLCAN_COMMANDS = (
    b"S6",
    b"S99",
    b"S",
    b"s031C",
    b"s03",
    b"s0G1C",
    b"O",
    b"OX",
    b"L",
    b"C",
    b"CC",
    b"V",
    b"VV",
    b"N",
    b"F",
    b"Z1",
    b"Z0",
    b"Z2",
    b"x",
    b"\x00",
    b"\xff",
    b"",
    b"X" * 80,
    b"t1232AABB",
    b"T1234567F8" + b"00" * 8,
    b"r7FF0",
    b"R1FFFFFFF8",
    b"t8001",
    b"t12390",
    b"T2000000000",
)


def port_seed_inputs() -> list[bytes]:
    """Seed inputs of the control and SLCAN targets: every fault and SLCAN command,
    well formed and not, numbers in range, beyond it and beyond any float."""
    from usmdrive.faults.control import ARGUMENTS, FAULT_NAMES, NUMBERS

    control = TARGETS.index("control")
    lines = [b"*IDN?;*OPC?;SYST:TIME?", b"FAULT:LIST?;FAULT:COUN?;SYST:ERR?", b"FAULT:CLE ALL"]
    for kind, name in FAULT_NAMES.items():
        head = f"FAULT:INJ {name.short_form()}"
        number = NUMBERS.get(kind)
        if number is None:
            args = ["STAT", "A", "ROT", "BP", "BOTH", "X"][: max(1, len(ARGUMENTS[kind]))]
            lines += [f"{head},{a}".encode() for a in args] + [head.encode()]
        else:
            for value in (
                repr(number.high),
                repr(number.low),
                "1E+999999999",
                "-1e999999999",
                "1e999999 KHZ",
                "1e-320",
                "-0",
                "MAX",
                "MIN",
                "DEF",
                "9.5.3",
                "'1'",
            ):
                lines.append(f"{head},{value}".encode())
        lines.append(f"FAULT:CLE {name.short_form()}".encode())
    slcan = TARGETS.index("slcan")
    seeds = [bytes([control, 3]) + line + b"\n" for line in lines]
    seeds.append(bytes([control, 7]) + b"\n".join(lines) + b"\n")
    seeds += [bytes([slcan, 5]) + b"O\r" + c + b"\r" for c in SLCAN_COMMANDS]
    seeds.append(bytes([slcan, 9]) + b"\r".join(SLCAN_COMMANDS) + b"\r")
    return seeds


def port_dictionary_tokens() -> list[str]:
    """The control port's and SLCAN's words, for libFuzzer's ``-dict``."""
    from usmdrive.faults.control import FAULT_NAMES, NUMBERS, SPECS

    tokens = {
        "FAULT:INJ ",
        "FAULT:CLE ",
        "ALL",
        "BOTH",
        "STAT",
        "ROT",
        "AP",
        "BP",
        "\r",
        "1E+999999999",
        "t",
        "T",
        "r",
        "R",
        "S6",
        "O",
        "L",
        "C",
        "F",
        "Z1",
        "V",
        "N",
    }
    for spec in SPECS:
        tokens.add(spec.header.short_form())
    for name in FAULT_NAMES.values():
        tokens.add(name.short_form())
    for number in NUMBERS.values():
        if number.unit is not None:
            tokens.update(number.unit.suffixes)
    return sorted(tokens)


# ------------------------------------------------------------------ seeds
def seed_inputs(count: int) -> list[bytes]:
    """Inputs for every target, drawn from the protocol's Hypothesis strategies."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import strategies as st

    from usmdrive.testing import strategies as usm

    lines = st.lists(
        st.one_of(usm.valid_commands(), usm.invalid_commands()), min_size=1, max_size=5
    ).map(lambda us: usm.join_units([u.text for u in us]).encode() + b"\n")
    stream = st.lists(st.one_of(lines, usm.garbage_line(max_size=60)), min_size=1, max_size=4).map(
        b"".join
    )
    seeds: list[bytes] = []

    @settings(
        max_examples=count,
        database=None,
        deadline=None,
        derandomize=True,
        suppress_health_check=list(HealthCheck),
    )
    @given(selector=st.integers(0, len(TARGETS) - 1), cut=st.integers(0, 255), data=stream)
    def draw(selector: int, cut: int, data: bytes) -> None:
        seeds.append(bytes([selector, cut]) + data)

    draw()
    return seeds


def write_seeds(corpus: Path, count: int) -> int:
    """Add seed inputs to ``corpus`` (named by content); returns how many were new."""
    corpus.mkdir(parents=True, exist_ok=True)
    new = 0
    for data in [*seed_inputs(count), *port_seed_inputs()]:
        path = corpus / ("seed-" + hashlib.sha1(data).hexdigest())
        if not path.exists():
            path.write_bytes(data)
            new += 1
    return new


def dictionary_tokens() -> list[str]:
    """The protocol's words, for libFuzzer's ``-dict``: mutations splice them in."""
    from usmdrive.protocol import COMMAND_TABLE
    from usmdrive.protocol.arguments import ChoiceParam, NumericParam

    tokens = {
        ";",
        ";:",
        ":",
        "?",
        "*",
        ",",
        " ",
        "\t",
        "\n",
        "\r\n",
        "#H",
        "#Q",
        "#B",
        "'",
        '"',
        "ON",
        "OFF",
        "MIN",
        "MAX",
        "DEF",
        "MINIMUM",
        "MAXIMUM",
        "DEFAULT",
        "1e400",
    }
    for spec in COMMAND_TABLE:
        tokens.add(spec.header.short_form())
        tokens.update(node.long for node in spec.header.nodes)
        tokens.update(node.short for node in spec.header.nodes)
        for param in (spec.param, spec.query_param):
            if isinstance(param, ChoiceParam):
                tokens.update(m.short for m, _ in param.keywords)
                tokens.update(m.long for m, _ in param.keywords)
            if isinstance(param, NumericParam) and param.unit is not None:
                tokens.update(param.unit.suffixes)
                tokens.update((repr(param.low), repr(param.high)))
    return sorted(tokens)


def write_dictionary(path: Path) -> None:
    """Write :func:`dictionary_tokens` in libFuzzer's dictionary format."""
    lines = []
    for token in sorted({*dictionary_tokens(), *port_dictionary_tokens()}):
        escaped = "".join(
            c if c.isalnum() or c in " :;?*,#.+-_" else f"\\x{ord(c):02x}" for c in token
        )
        lines.append(f'"{escaped}"')
    path.write_text("\n".join(lines) + "\n", encoding="ascii")


# --------------------------------------------------------------- fuzzing
def atheris_available() -> bool:
    """Whether atheris imports here."""
    try:
        import atheris  # noqa: F401
    except ImportError:
        return False
    return True


def run_child(args: argparse.Namespace) -> None:
    """The atheris process: instrument the package, hand the harness to libFuzzer."""
    import atheris

    from usmdrive import jit

    # The numeric kernels load before instrumenting: numba cannot compile the bytecode
    # atheris rewrites (the process exits), and their branches are arithmetic, not input.
    jit.compile_kernels(every=True)
    with atheris.instrument_imports(include=["usmdrive"]):
        import usmdrive.bench.can.attach
        import usmdrive.faults.control
        import usmdrive.protocol
        import usmdrive.sim  # noqa: F401
    harness = Harness(args.target, Path(args.crash_dir), args.strict_firmware)
    argv = [
        sys.argv[0],
        str(args.corpus),
        f"-artifact_prefix={args.crash_dir}/",
        f"-dict={args.dict}",
        f"-timeout={args.timeout}",
        f"-seed={args.seed}",
        "-rss_limit_mb=4096",
        f"-max_len={args.max_len}",
        "-print_final_stats=1",
    ]
    if args.runs is not None:
        argv.append(f"-runs={args.runs}")
    if args.max_seconds is not None:
        argv.append(f"-max_total_time={args.max_seconds}")

    def one(data: bytes) -> None:
        harness(data)

    atheris.Setup(argv, one)
    atheris.Fuzz()  # libFuzzer exits the process when it is done


_DONE = re.compile(r"Done (\d+) runs in (\d+) second")


def run_atheris(args: argparse.Namespace) -> dict[str, object]:
    """Fuzz in a child process (libFuzzer exits when done); the figures from its log."""
    cmd = [
        sys.executable,
        os.path.abspath(__file__),
        "--child",
        "--corpus",
        str(args.corpus),
        "--crash-dir",
        str(args.crash_dir),
        "--timeout",
        str(args.timeout),
        "--seed",
        str(args.seed),
        "--max-len",
        str(args.max_len),
        "--dict",
        str(args.dict),
    ]
    if args.target:
        cmd += ["--target", args.target]
    if args.runs is not None:
        cmd += ["--runs", str(args.runs)]
    if args.max_seconds is not None:
        cmd += ["--max-seconds", str(args.max_seconds)]
    if args.strict_firmware:
        cmd.append("--strict-firmware")
    start = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    elapsed = time.monotonic() - start
    log = proc.stderr
    if args.log is not None:
        Path(args.log).write_text(log, encoding="utf-8")
    sys.stderr.write(log[-4000:])
    done = _DONE.search(log)
    return {
        "fuzzer": "atheris",
        "exit_status": proc.returncode,
        # libFuzzer's count; a run that stopped at a crash has none
        "runs": int(done.group(1)) if done else None,
        "seconds": round(elapsed, 1),
        "firmware_findings": sum(1 for p in Path(args.crash_dir).glob("firmware-*")),
    }


def run_hypothesis(args: argparse.Namespace) -> dict[str, object]:
    """The fallback without atheris: the same harness on Hypothesis-drawn bytes."""
    from hypothesis import HealthCheck, given, seed, settings
    from hypothesis import strategies as st

    from usmdrive.testing import strategies as usm

    harness = Harness(args.target, Path(args.crash_dir), args.strict_firmware)
    limit = args.max_seconds if args.max_seconds is not None else float("inf")
    runs = args.runs if args.runs is not None else 10**9
    start = time.monotonic()
    corpus = Path(args.corpus)
    seeds = [p.read_bytes() for p in sorted(corpus.iterdir())]
    data = st.one_of(
        st.sampled_from(seeds),
        st.binary(max_size=args.max_len),
        st.tuples(
            st.integers(0, 255), st.integers(0, 255), usm.garbage_bytes(max_size=args.max_len)
        ).map(lambda t: bytes(t[:2]) + t[2]),
    )

    crash: list[bytes] = []

    @seed(args.seed)  # as libFuzzer's -seed: the same run again
    @settings(
        max_examples=runs, database=None, deadline=None, suppress_health_check=list(HealthCheck)
    )
    @given(data=data)
    def one(data: bytes) -> None:
        if time.monotonic() - start > limit:
            return
        if harness.runs < FALLBACK_CORPUS_LIMIT:
            # Kept like libFuzzer's corpus, so --coverage measures what was run.
            (corpus / ("input-" + hashlib.sha1(data).hexdigest())).write_bytes(data)
        try:
            harness(data)
        except Exception:
            crash.append(data)
            raise

    status = 0
    try:
        one()
    except Exception as exc:  # a crash: saved like libFuzzer's artifacts
        status = 1
        if crash:
            name = "crash-" + hashlib.sha1(crash[-1]).hexdigest()
            (Path(args.crash_dir) / name).write_bytes(crash[-1])
        sys.stderr.write(f"fuzz_protocol: crash: {type(exc).__name__}: {exc}\n")
    return {
        "fuzzer": "hypothesis-fallback",
        "exit_status": status,
        "runs": harness.runs,
        "seconds": round(time.monotonic() - start, 1),
        "firmware_findings": harness.findings,
    }


# --------------------------------------------------------------- coverage
def replay(paths: Iterable[Path], target: str | None) -> Harness:
    """Run each input once (exceptions reported, not raised)."""
    harness = Harness(target)
    for path in paths:
        try:
            harness(path.read_bytes())
        except Exception as exc:
            sys.stderr.write(f"fuzz_protocol: {path.name}: {type(exc).__name__}: {exc}\n")
    return harness


def measure_coverage(paths: list[Path], target: str | None) -> dict[str, object]:
    """Line and branch coverage of ``usmdrive.protocol`` from replaying ``paths`` (and,
    under ``ports``, of the modules behind the control and SLCAN targets)."""
    import coverage

    loaded = [name for name in sys.modules if name.startswith("usmdrive")]
    if loaded:
        raise RuntimeError(f"usmdrive is imported before coverage starts: {loaded[:3]}")
    cov = coverage.Coverage(branch=True, source=_measured_dirs(), data_file=None)
    cov.start()
    try:
        replay(paths, target)
    finally:
        cov.stop()
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "coverage.json"
        cov.json_report(outfile=str(out))
        files = json.loads(out.read_text())["files"]
    totals = _summed(summary for name, summary in _file_summaries(files)
                     if "/protocol/" in name)
    return {
        "inputs_replayed": len(paths),
        "ports": port_coverage(files),
        "line_percent": round(
            100.0 * totals["covered_lines"] / max(totals["num_statements"], 1), 1
        ),
        "branch_percent": round(
            100.0 * totals["covered_branches"] / max(totals["num_branches"], 1), 1
        ),
        "lines": f"{totals['covered_lines']}/{totals['num_statements']}",
        "branches": f"{totals['covered_branches']}/{totals['num_branches']}",
    }


#: the modules behind the control and SLCAN targets, whose coverage is reported apart
PORT_MODULES = ("usmdrive.faults.control", "usmdrive.bench.can.slcan")


def _measured_dirs() -> list[str]:
    """The directories of ``usmdrive.protocol`` and of :data:`PORT_MODULES`, found
    without importing the package (coverage must start first)."""
    from importlib.machinery import PathFinder

    spec = PathFinder.find_spec("usmdrive")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("usmdrive is not installed")
    root = Path(next(iter(spec.submodule_search_locations)))
    modules = ("usmdrive.protocol", *(m.rpartition(".")[0] for m in PORT_MODULES))
    return sorted({str(root.joinpath(*m.split(".")[1:])) for m in modules})


def _file_summaries(files: dict) -> list[tuple[str, dict]]:
    return [(name.replace("\\", "/"), data["summary"]) for name, data in files.items()]


def _summed(summaries: Iterable[dict]) -> dict[str, int]:
    keys = ("covered_lines", "num_statements", "covered_branches", "num_branches")
    totals = dict.fromkeys(keys, 0)
    for summary in summaries:
        for key in keys:
            totals[key] += summary[key]
    return totals


def port_coverage(files: dict) -> dict[str, str]:
    """Covered lines and branches of each of :data:`PORT_MODULES` (``covered/total``)."""
    out = {}
    for module in PORT_MODULES:
        suffix = module.replace(".", "/") + ".py"
        t = _summed(summary for name, summary in _file_summaries(files) if name.endswith(suffix))
        out[module] = (
            f"lines {t['covered_lines']}/{t['num_statements']}, "
            f"branches {t['covered_branches']}/{t['num_branches']}"
        )
    return out


# ------------------------------------------------------------------ main
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=None, help="stop after N inputs")
    parser.add_argument(
        "--max-seconds", type=int, default=None, help="stop after S seconds (neither: 10 s)"
    )
    parser.add_argument(
        "--target",
        choices=TARGETS,
        default=None,
        help="fuzz one target only (default: the first byte chooses)",
    )
    parser.add_argument(
        "--corpus",
        type=Path,
        default=None,
        help="corpus directory, kept and grown (default: a temporary one)",
    )
    parser.add_argument(
        "--crash-dir",
        type=Path,
        default=None,
        help="where crash-, timeout- and firmware- inputs land (default: a temporary one, printed)",
    )
    parser.add_argument(
        "--coverage",
        action="store_true",
        help="replay the corpus under coverage.py; print line/branch %%",
    )
    parser.add_argument(
        "--replay",
        type=Path,
        nargs="+",
        default=None,
        metavar="INPUT",
        help="run these inputs (files or directories) once and stop",
    )
    parser.add_argument("--seed", type=int, default=1, help="libFuzzer's seed")
    parser.add_argument(
        "--timeout",
        type=int,
        default=20,
        help="seconds one input may take before it counts as a hang",
    )
    parser.add_argument("--max-len", type=int, default=1024, help="longest input, bytes")
    parser.add_argument(
        "--seeds",
        type=int,
        default=SEED_COUNT,
        help="seed inputs drawn from the Hypothesis strategies",
    )
    parser.add_argument(
        "--fallback",
        action="store_true",
        help="use the Hypothesis fallback even where atheris imports",
    )
    parser.add_argument(
        "--strict-firmware",
        action="store_true",
        help="a firmware failure (error 100) is a crash, not a finding",
    )
    parser.add_argument("--log", type=Path, default=None, help="write libFuzzer's log here")
    parser.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--dict", type=Path, default=None, help=argparse.SUPPRESS)
    return parser


def _inputs(paths: Iterable[Path]) -> list[Path]:
    out: list[Path] = []
    for path in paths:
        out.extend(sorted(p for p in path.iterdir() if p.is_file()) if path.is_dir() else [path])
    return out


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.child:
        run_child(args)
        return 0
    if args.replay is not None:
        paths = _inputs(args.replay)
        harness = replay(paths, args.target)
        print(json.dumps({"replayed": len(paths), "firmware_findings": harness.findings}))
        return 0
    if args.runs is None and args.max_seconds is None:
        args.max_seconds = 10
    with tempfile.TemporaryDirectory(prefix="fuzz-protocol-") as tmp:
        args.corpus = args.corpus or Path(tmp) / "corpus"
        args.crash_dir = args.crash_dir or Path(tmp) / "crashes"
        args.crash_dir.mkdir(parents=True, exist_ok=True)
        seeded = _seed_in_child(args)
        use_atheris = atheris_available() and not args.fallback
        args.dict = Path(tmp) / "protocol.dict"
        write_dictionary(args.dict)
        summary = run_atheris(args) if use_atheris else run_hypothesis(args)
        artifacts = sorted(p.name for p in args.crash_dir.iterdir())
        summary.update(
            {
                "target": args.target or "all",
                "seed_inputs_added": seeded,
                "corpus_size": sum(1 for _ in args.corpus.iterdir()),
                "crashes": [a for a in artifacts if a.startswith("crash-")],
                "hangs": [a for a in artifacts if a.startswith(("timeout-", "oom-"))],
                "firmware_finding_files": [a for a in artifacts if a.startswith("firmware-")],
                "crash_dir": str(args.crash_dir) if args.crash_dir.parent != Path(tmp) else None,
            }
        )
        if args.coverage:
            summary["coverage_usmdrive_protocol"] = _coverage_in_child(args)
        print(json.dumps(summary, indent=2))
        failed = summary["crashes"] or summary["hangs"] or summary["exit_status"] not in (0,)
        return 1 if failed else 0


def _seed_in_child(args: argparse.Namespace) -> int:
    """Write the seeds from a fresh process (this one must not import usmdrive yet)."""
    return int(_python_child(["--write-seeds", str(args.corpus), str(args.seeds)]))


def _coverage_in_child(args: argparse.Namespace) -> dict[str, object]:
    """Measure in a fresh process, so coverage starts before usmdrive is imported."""
    paths = [str(args.corpus), str(args.crash_dir)]
    return json.loads(_python_child(["--measure", args.target or "", *paths]))


def _python_child(command: list[str]) -> str:
    proc = subprocess.run(
        [sys.executable, os.path.abspath(__file__), *command],
        capture_output=True,
        text=True,
        check=False,
    )
    if proc.returncode != 0:
        raise SystemExit(f"fuzz_protocol: {command[0]} failed:\n{proc.stderr[-2000:]}")
    return proc.stdout


def _helper(argv: list[str]) -> Callable[[], None] | None:
    if argv[:1] == ["--write-seeds"]:
        return lambda: print(write_seeds(Path(argv[1]), int(argv[2])))

    if argv[:1] == ["--measure"]:
        target = argv[1] or None
        return lambda: print(
            json.dumps(measure_coverage(_inputs(Path(p) for p in argv[2:]), target))
        )
    return None


if __name__ == "__main__":
    helper = _helper(sys.argv[1:])
    if helper is not None:
        helper()
        sys.exit(0)
    sys.exit(main())
