"""The ``usmdrive`` command line: wiring only; each subcommand lives in ``usmdrive.commands``."""

from __future__ import annotations

import argparse
import importlib
import re
import sys
from collections.abc import Sequence

from usmdrive import __version__, interrupts
from usmdrive.errors import UsmdriveError

#: subcommand name -> module in usmdrive.commands providing ``HELP``, ``add_arguments``, ``run``
COMMANDS: dict[str, str] = {
    "params": "usmdrive.commands.params_cmd",
    "sweep": "usmdrive.commands.sweep_cmd",
    "bench": "usmdrive.commands.bench_cmd",
    "serve": "usmdrive.commands.serve_cmd",
    "scope": "usmdrive.commands.scope_cmd",
    "host": "usmdrive.commands.host_cmd",
    "track": "usmdrive.commands.track_cmd",
    "report": "usmdrive.commands.report_cmd",
}


#: a value, not an option, though it starts with '-': a negative number, a range or a
#: list beginning with one (``-180:180:15``, ``-1e-3``, ``-5,0,5``)
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)[0-9eE.+\-:,]*$")


class _Parser(argparse.ArgumentParser):
    """argparse that reports a usage error as one line and exit status 2.

    Option values may start with ``-`` in the ``--opt VALUE`` form too, when they read as
    numbers: no option of usmdrive looks like a negative number.
    """

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"usmdrive: error: {message}\n")
        raise SystemExit(2)

    def _parse_optional(self, arg_string: str):  # type: ignore[no-untyped-def]
        if _NEGATIVE_VALUE.match(arg_string):
            return None  # a positional or an option's value
        return super()._parse_optional(arg_string)


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The parser with every subcommand registered, or only ``command``'s.

    Each subcommand's module is imported to register it, and some import the numeric
    stack (numba, scipy): a parser of one command imports only that command's.
    """
    parser = _Parser(prog="usmdrive", description="Ultrasonic motor drive emulator")
    parser.add_argument("--version", action="version", version=f"usmdrive {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for name, module_name in COMMANDS.items():
        if command is not None and name != command:
            continue
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=module.HELP, description=module.HELP)
        p.add_argument(
            "--params",
            metavar="FILE",
            default=None,
            help="TOML parameter file overlaid on the published motor",
        )
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    words = list(sys.argv[1:] if argv is None else argv)
    # the command comes first; anything else (--help, --version, a typo) gets them all
    parser = build_parser(words[0] if words and words[0] in COMMANDS else None)
    if not words:
        sys.stderr.write(parser.format_usage())
        sys.stderr.write("usmdrive: error: a command is required ('usmdrive -h' lists them)\n")
        return 2
    args = parser.parse_args(argv)
    try:
        # Ctrl-C is a KeyboardInterrupt, never raised inside a kernel's callback
        with interrupts.interrupts_deferred_from_numba():
            return int(args._run(args) or 0)
    except UsmdriveError as exc:
        sys.stderr.write(f"usmdrive: error: {exc}\n")
        return 2
    except OSError as exc:
        # a file the user named cannot be written or read (a plot, a report directory,
        # a results or log file): say which and why in one line
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"usmdrive: error:{where}: {exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("usmdrive: interrupted\n")
        return 130
