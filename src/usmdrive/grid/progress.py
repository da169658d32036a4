"""Progress bars for long runs: tqdm on stderr, off when stderr is not a terminal."""

from __future__ import annotations

import os
import sys

from tqdm import tqdm

#: bar width when the terminal reports no size (a pty nobody sized), characters
FALLBACK_COLUMNS = 80


def progress_bar(total: int, label: str, quiet: bool = False) -> tqdm:
    """A bar of ``total`` steps on stderr; disabled with ``quiet`` or when not a tty."""
    disable = quiet or not sys.stderr.isatty()
    try:
        columns = os.get_terminal_size(sys.stderr.fileno()).columns
    except (OSError, ValueError, AttributeError):
        columns = 0
    # tqdm draws nothing on a terminal of width 0: follow the width only when there is one
    sized = {"dynamic_ncols": True} if columns > 0 else {"ncols": FALLBACK_COLUMNS}
    return tqdm(total=total, desc=label, file=sys.stderr, disable=disable, unit="pt",
                leave=False, **sized)
