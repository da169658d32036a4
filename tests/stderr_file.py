"""A server's stderr kept in a temporary file, never an unread pipe.

A server that writes more than a pipe holds (64 KiB) to a pipe nobody reads blocks,
so tests that start one give it a file and read it back when they need the text.
"""

from __future__ import annotations

import tempfile


class StderrFile:
    """A temporary file to pass as ``stderr=`` to ``subprocess.Popen``."""

    def __init__(self) -> None:
        self.handle = tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace")  # noqa: SIM115 (closed in close)

    def text(self) -> str:
        """All the process wrote so far."""
        self.handle.flush()
        self.handle.seek(0)
        return self.handle.read()

    def close(self) -> None:
        self.handle.close()
