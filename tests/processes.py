"""The processes running on this machine, as /proc lists them (Linux)."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def state(proc: Path) -> str:
    """A process's state letter (``R``, ``S``, ``Z`` for a zombie, ...) from its /proc
    directory; raises OSError if it is gone."""
    # the command name in parentheses may hold spaces or parentheses itself
    return (proc / "stat").read_text().rsplit(")", 1)[1].split()[0]


def running(chosen: Callable[[Path], bool]) -> list[tuple[int, str]]:
    """Pid and command line of every live process but this one for which
    ``chosen(its /proc directory)`` is true (zombies and processes that end meanwhile,
    or whose details may not be read, are left out)."""
    found = []
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit() or int(proc.name) == os.getpid():
            continue
        try:
            if not chosen(proc):
                continue
            letter = state(proc)
            line = (proc / "cmdline").read_bytes().replace(b"\0", b" ").decode().strip()
        except OSError:
            continue
        if letter not in ("Z", "X"):
            found.append((int(proc.name), line))
    return found
