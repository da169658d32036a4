"""``usmdrive host PORT``: an interactive SCPI prompt on a drive's serial port."""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import TextIO

from usmdrive import params
from usmdrive.errors import UsageError
from usmdrive.host.client import DriveClient
from usmdrive.host.errors import DriveConnectionError, DriveProtocolError, DriveTimeout

HELP = "interactive prompt: send SCPI lines to a drive's serial port, print replies and errors"

PROMPT = "usmdrive> "
QUIT_WORDS = frozenset({"quit", "exit"})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("port", metavar="PORT", help="serial port path or pyserial URL")
    parser.add_argument(
        "--timeout",
        type=float,
        default=2.0,
        metavar="S",
        help="seconds to wait for each reply (default 2)",
    )
    parser.add_argument(
        "--history",
        metavar="FILE",
        default=None,
        help="keep line history in FILE across sessions (none by default)",
    )


@contextlib.contextmanager
def _line_history(path: str | None, interactive: bool) -> Iterator[None]:
    """readline editing for a person at a terminal; history persisted only to ``path``."""
    if not interactive:
        yield
        return
    try:
        import readline
    except ImportError:  # a Python built without readline still works, unedited
        yield
        return
    history = None if path is None else Path(path).expanduser()
    if history is not None and history.exists():
        with contextlib.suppress(OSError):
            readline.read_history_file(history)
    try:
        yield
    finally:
        if history is not None:
            try:
                readline.write_history_file(history)
            except OSError as exc:
                sys.stderr.write(f"usmdrive: cannot save history to {history}: {exc}\n")


def _lines(stdin: TextIO, interactive: bool) -> Iterator[str]:
    """Typed lines until EOF; a prompt only for a person at a terminal.

    At the prompt Ctrl-C cancels the line being typed (a fresh prompt follows), as in
    a shell; Ctrl-D (end of input) quits.
    """
    while True:
        if interactive:
            try:
                yield input(PROMPT)
            except EOFError:
                sys.stdout.write("\n")
                return
            except KeyboardInterrupt:
                sys.stdout.write("\n")
                continue
        else:
            line = stdin.readline()
            if not line:
                return
            yield line.rstrip("\r\n")


def session(
    drive: DriveClient, stdin: TextIO, stdout: TextIO, stderr: TextIO, interactive: bool
) -> int:
    """Run the prompt loop on an open client; returns the exit status."""
    for typed in _lines(stdin, interactive):
        line = typed.strip()
        if not line:
            continue
        if line.lower() in QUIT_WORDS:
            break
        try:
            result = drive.exchange(line)
        except UsageError as exc:
            stderr.write(f"{exc}\n")
            continue
        except (DriveTimeout, DriveProtocolError) as exc:
            # The client has resynchronised (or will before the next line): a late
            # reply to this line is never printed as the next line's.
            stderr.write(
                f"timeout: {exc}\n" if isinstance(exc, DriveTimeout) else f"error: {exc}\n"
            )
            continue
        except DriveConnectionError as exc:
            stderr.write(f"usmdrive: error: {exc}\n")
            return 1
        except KeyboardInterrupt:
            # Ctrl-C while waiting for the drive cancels this line; the client is out
            # of step and resynchronises before the next one.
            stderr.write("cancelled\n")
            continue
        if result.message is not None:
            stdout.write(f"{result.message}\n")
        for code, text in result.errors:
            stderr.write(f'error {code},"{text}"\n')
        missing = result.queries - len(result.replies)
        if missing > 0 and not result.errors:
            stderr.write(
                f"warning: {missing} of {result.queries} queries got no reply "
                "and no error was queued\n"
            )
        elif missing < 0:
            # more units than queries: the drive ran this line joined to another's
            stderr.write(
                f"warning: {len(result.replies)} replies to {result.queries} queries: the"
                " line ran joined to another (a departed host's half line, PROTOCOL.md 1)\n"
            )
        stdout.flush()
        stderr.flush()
    return 0


def run(args: argparse.Namespace) -> int:
    params_file = getattr(args, "params", None)
    if params_file is not None:
        params.load(params_file)  # a bad --params file is refused (exit 2), as everywhere
    interactive = sys.stdin.isatty()
    with (
        DriveClient(args.port, timeout=args.timeout) as drive,
        _line_history(args.history, interactive),
    ):
        try:
            return session(drive, sys.stdin, sys.stdout, sys.stderr, interactive)
        except KeyboardInterrupt:
            sys.stdout.write("\n")
            return 0
