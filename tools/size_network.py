#!/usr/bin/env python3
"""Re-derive the boost matching network from the parameter set and write it back.

The series inductance and turns ratio follow from the piezo loads (C0 and the motional
branch of the plant), so they must be re-derived whenever the plant is recalibrated:
``tools/calibrate.py`` runs this at its end. Only the derived lines of
``[power.network]`` are rewritten; the rest of the file keeps its layout.
"""

from __future__ import annotations

from pathlib import Path

from param_file import rewrite, run_on_published
from usmdrive import params
from usmdrive.power.sizing import size_network

FIELDS = ("series_inductance_h", "turns_ratio", "source")


def write(path: Path) -> None:
    """Size the network for the set in ``path`` (overlaid on the published motor) and
    rewrite its lines."""
    sized = size_network(params.load(path))
    rewrite(path, {f"power.network.{name}": getattr(sized, name) for name in FIELDS},
            "size_network")
    print(f"series_inductance_h = {sized.series_inductance_h!r}")
    print(f"turns_ratio = {sized.turns_ratio!r}")


def main() -> int:
    return run_on_published(write)


if __name__ == "__main__":
    raise SystemExit(main())
