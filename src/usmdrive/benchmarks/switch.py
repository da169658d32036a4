"""Switch-exact chain against the independent reference: ``switch_ref_error_pct``.

The reference integrator (``tools/exact_reference.py``, scipy ``solve_ivp`` with events
on the diodes' commutations) is not part of the package: it is the tests' check on the
chain, and a second copy here could drift from it. The benchmark loads it from the
source tree it runs in; where there is none (an installed package), the figure is
reported as ``None``.
"""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType
from typing import Any

from usmdrive.modes import Mode
from usmdrive.params import Params

#: the reference, relative to the source tree's root
REFERENCE = Path("tools") / "exact_reference.py"
#: (fraction of full amplitude, periods) run from rest on A' in DUAL at 47.5 kHz, 30°
CASES = ((0.2, 48), (1.0, 24))


def _reference() -> ModuleType | None:
    """The reference module of the source tree this package runs from, if there is one."""
    path = Path(__file__).resolve().parents[3] / REFERENCE
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location("exact_reference", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules.setdefault("exact_reference", module)  # its dataclasses look it up there
    spec.loader.exec_module(module)
    return module


def run(params: Params) -> dict[str, Any]:
    """``switch_ref_error_pct``: the largest difference between the chain and the
    reference (per-period fundamental or RMS of the waveform, % of its peak) over
    :data:`CASES`, or None without the reference."""
    reference = _reference()
    if reference is None:
        return {"switch_ref_error_pct": None}
    worst = 0.0
    for fraction, periods in CASES:
        regs = reference.scaled_registers(params, Mode.DUAL, 30.0, fraction)
        out = reference.compare(params, 2, [(regs, periods)])
        worst = max(worst, out["fundamental_pct"], out["rms_pct"])
    return {"switch_ref_error_pct": worst}
