"""Progress bars for long runs: tqdm on stderr, off when stderr is not a terminal."""

from __future__ import annotations

import sys

from tqdm import tqdm


def progress_bar(total: int, label: str, quiet: bool = False) -> tqdm:
    """A bar of ``total`` steps on stderr; disabled with ``quiet`` or when not a tty."""
    disable = quiet or not sys.stderr.isatty()
    return tqdm(total=total, desc=label, file=sys.stderr, disable=disable, unit="pt",
                dynamic_ncols=True, leave=False)
