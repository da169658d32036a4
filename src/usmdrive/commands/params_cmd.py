"""``usmdrive params``: print every parameter with its unit and source."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from usmdrive import params

HELP = "print the parameter set (value, unit, source of every parameter)"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")


def overridden_names(overlay: Mapping[str, Any], prefix: str = "") -> set[str]:
    """Dotted names of the parameters a ``--params`` file sets (its leaves)."""
    names: set[str] = set()
    for key, value in overlay.items():
        name = f"{prefix}.{key}" if prefix else key
        if isinstance(value, Mapping):
            names |= overridden_names(value, name)
        else:
            names.add(name)
    return names


def run(args: argparse.Namespace) -> int:
    p = params.load(args.params)
    rows = params.describe(p)
    if args.params is not None:
        # a value the file sets is the file's, not the published motor's
        given = overridden_names(params.read_toml(Path(args.params)))
        for r in rows:
            if r["name"] in given:
                r["source"] = f"--params {args.params}"
    if args.json:
        json.dump({"parameters": rows}, sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        value = f"{r['value']!s:>14}"
        sys.stdout.write(f"{r['name']:<{width}}  {value} {r['unit']:<10} {r['source']}\n")
    return 0
