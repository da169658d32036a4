"""The output directory of a command that writes several files (``report``, ``scope``)."""

from __future__ import annotations

from pathlib import Path

from usmdrive.errors import UsageError


def output_directory(text: str, force: bool, option: str = "") -> Path:
    """The directory ``text``, checked before anything is computed or created.

    Refuses (UsageError) a path that is not a directory, a directory that is not empty
    unless ``force`` (an earlier run's files are never overwritten silently), and a
    missing parent. ``option`` (e.g. ``"--out "``) prefixes the messages.
    """
    path = Path(text)
    if path.exists() and not path.is_dir():
        raise UsageError(f"{option}{text}: exists and is not a directory")
    if path.is_dir() and any(path.iterdir()) and not force:
        raise UsageError(f"{option}{text}: directory is not empty (--force to write into it)")
    if not path.parent.is_dir():
        raise UsageError(f"{option}{text}: no directory {str(path.parent)!r} to create it in")
    return path
