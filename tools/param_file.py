"""Rewrite values of the shipped parameter file in place, keeping its layout.

The fit and the sizing tools each own a few lines of the file; the rest (comments,
order, the other tables) stays as written.
"""

from __future__ import annotations

import re
import sys
from collections.abc import Callable
from importlib import resources
from pathlib import Path

from usmdrive import params


def published_path() -> Path:
    """The parameter file of the published motor inside the installed package."""
    return Path(str(resources.files("usmdrive.data").joinpath(params.PUBLISHED)))


def literal(value: object) -> str:
    """``value`` as a TOML literal (strings quoted, numbers by their repr)."""
    return f'"{value}"' if isinstance(value, str) else repr(value)


def rewrite(path: Path, values: dict[str, object], tool: str) -> None:
    """Set each dotted ``name`` (``section.key``) of ``values`` in ``path``.

    Raises
    ------
    SystemExit
        When a key is not found exactly once in its table (``tool`` names the caller).
    """
    text = path.read_text(encoding="utf-8")
    for name, value in values.items():
        *table, key = name.split(".")
        header = "[" + ".".join(table) + "]"
        start = text.find(header)
        if start < 0:
            raise SystemExit(f"{tool}: table {header} not found in {path.name}")
        end = text.find("\n[", start + 1)
        end = len(text) if end < 0 else end
        line = f"{key} = {literal(value)}"
        block, count = re.subn(rf"^{key} = .*$", lambda _m, ln=line: ln, text[start:end],
                               flags=re.M)
        if count != 1:
            raise SystemExit(f"{tool}: {name} not found once in {path.name}")
        text = text[:start] + block + text[end:]
    path.write_text(text, encoding="utf-8")


def run_on_published(write: Callable[[Path], None]) -> int:
    """A sizing tool's command line: ``write`` the shipped file, say so on stderr."""
    path = published_path()
    write(path)
    print(f"wrote {path.name}", file=sys.stderr)
    return 0
