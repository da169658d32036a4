"""Run every command of the command table under an audit hook; print what it saw, as JSON.

Run as a script in a fresh interpreter (``python audit_commands.py``): an audit hook
can never be removed, so it must not live in the test process. Every command is sent
with valid arguments and with hostile ones (code, paths, format strings) through the
same :class:`Interpreter` and firmware model ``usmdrive serve`` uses. A first pass
warms up lazy imports; every audit event raised while the interpreter handles a line
is recorded, flagged when it comes from inside the import system.
"""

from __future__ import annotations

import json
import sys

from usmdrive import jit, params
from usmdrive.protocol import Interpreter
from usmdrive.protocol.arguments import BooleanParam, ChoiceParam, NumericParam, ParamSpec
from usmdrive.protocol.commands import COMMAND_TABLE
from usmdrive.sim import ClockKind, Engine

#: audit events that touch the filesystem, run code or reach outside the process
WATCHED_PREFIXES = ("open", "os.", "exec", "compile", "subprocess.", "socket.", "shutil.",
                    "ctypes.", "import", "builtins.input", "code.", "pickle.", "marshal.",
                    "glob.", "tempfile.", "urllib.", "http.", "webbrowser.", "sqlite3.")

HOSTILE_ARGUMENTS = (
    "__import__('os').system('touch usm-pwned')",  # in the run's working directory
    "eval(\"1\")", "exec", "/etc/passwd", "../../../../etc/shadow", "'/tmp/x'",
    '"/dev/mem"', "%s%s%s%n", "{0.__class__.__mro__}", "${HOME}", "$(id)", "`id`",
    "1;:SYST:ERR?", "#H41", "#B1", "1e999", "-1e999", "nan", "inf", "0x41", "A" * 200,
)


def valid_arguments(spec: ParamSpec | None) -> list[str]:
    """A few arguments the parameter accepts."""
    if spec is None:
        return [""]
    if isinstance(spec, NumericParam):
        low, high = spec.low, spec.high
        near_low = low + 0.001 * (high - low)  # SYST:STEP: a millisecond, not a minute
        values = [f"{near_low:.6g}"]
        if spec.integer:
            values = [str(int(low)), str(int(high))]
        return [*values, "MIN", "DEF"]
    if isinstance(spec, BooleanParam):
        return ["ON", "0"]
    if isinstance(spec, ChoiceParam):
        return [mnemonic.short for mnemonic, _ in spec.keywords]
    raise TypeError(f"unknown parameter spec {spec!r}")


def lines() -> list[str]:
    """Every command, set and query forms, with valid and with hostile arguments."""
    out = []
    for spec in COMMAND_TABLE:
        header = spec.id.value
        if spec.can_set:
            out += [f"{header} {arg}".rstrip() for arg in valid_arguments(spec.param)]
        if spec.can_query:
            out += [f"{header}? {arg}".rstrip() for arg in valid_arguments(spec.query_param)]
        for arg in HOSTILE_ARGUMENTS:
            out += [f"{header} {arg}", f"{header}? {arg}"]
    return out + [arg for arg in HOSTILE_ARGUMENTS]  # as headers, too


def main() -> int:
    engine = Engine(params.load(), ClockKind.VIRTUAL)
    # as ``usmdrive serve`` does before it announces the port: numba's first call scans
    # package metadata and loads its cache from disk, which no command may do
    jit.compile_kernels()
    interpreter = Interpreter(engine.firmware)
    events: list[dict[str, object]] = []
    state = {"active": False, "inside": False, "pass": 0}

    def in_import_system() -> bool:
        frame = sys._getframe(2)
        while frame is not None:
            if frame.f_code.co_filename.startswith("<frozen importlib"):
                return True
            frame = frame.f_back
        return False

    def hook(event: str, args: tuple[object, ...]) -> None:
        if not state["active"] or state["inside"] or not event.startswith(WATCHED_PREFIXES):
            return
        state["inside"] = True  # sys._getframe raises an event of its own
        try:
            events.append({"pass": state["pass"], "event": event, "args": repr(args)[:200],
                           "import": in_import_system()})
        finally:
            state["inside"] = False

    sys.addaudithook(hook)
    # Control: the hook does see a file being opened and code being compiled.
    state["active"] = True
    with open(__file__, "rb"):
        pass
    compile("1", "<control>", "eval")
    state["active"] = False
    replies = 0
    for run in (1, 2):
        state["pass"] = run
        for line in lines():
            state["active"] = True
            try:
                reply = interpreter.feed(line.encode("ascii") + b"\n")
            finally:
                state["active"] = False
            replies += reply.count(b"\n")
            interpreter.feed(b"*CLS\n")
    print(json.dumps({"lines": len(lines()), "replies": replies, "events": events}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
