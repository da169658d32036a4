"""The report page: published values beside the emulator's, as Markdown and JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Comparison:
    """One quantity, published and emulated.

    Attributes
    ----------
    group : str
        Which table it goes in.
    quantity : str
        What it is.
    unit : str
        Its unit.
    published : float or None
        The paper's value (None where the paper gives none).
    emulator : float
        The emulator's value.
    command : str
        How to get the emulator's value again.
    """

    group: str
    quantity: str
    unit: str
    published: float | None
    emulator: float
    command: str = ""

    @property
    def difference(self) -> float | None:
        """Emulator − published, in the quantity's unit."""
        if self.published is None:
            return None
        return self.emulator - self.published

    @property
    def difference_pct(self) -> float | None:
        """The difference relative to the published value, %."""
        if self.published is None or self.published == 0.0:
            return None
        return 100.0 * (self.emulator - self.published) / abs(self.published)

    def as_dict(self) -> dict[str, object]:
        """JSON-ready mapping (NaN and infinity as None)."""
        def clean(v: float | None) -> float | None:
            return None if v is None or not math.isfinite(v) else v

        return {"group": self.group, "quantity": self.quantity, "unit": self.unit,
                "published": clean(self.published), "emulator": clean(self.emulator),
                "difference": clean(self.difference),
                "difference_pct": clean(self.difference_pct), "command": self.command}


@dataclass(frozen=True)
class FigureLink:
    """A figure file of the report and its caption."""

    file: str
    caption: str


#: unit -> format of values in that unit
FORMATS = {"Hz": ".0f", "rpm": ".2f", "N·m": ".3f", "W": ".3f", "ms": ".4f", "%": ".1f"}


def _num(v: float | None, unit: str, signed: bool = False) -> str:
    if v is None:
        return "—"
    if math.isinf(v):
        return "∞"
    if math.isnan(v):
        return "n/a"
    spec = FORMATS.get(unit, ".4g")
    text = format(v, ("+" if signed else "") + spec)
    if v != 0.0 and float(text) == 0.0:  # below the unit's resolution: say how small
        text = format(v, ("+" if signed else "") + ".1e")
    return text


def table(rows: Sequence[Comparison]) -> list[str]:
    """Markdown table lines of ``rows``."""
    out = ["| quantity | unit | published | emulator | difference | difference (%) |",
           "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        out.append(f"| {r.quantity} | {r.unit} | {_num(r.published, r.unit)} | "
                   f"{_num(r.emulator, r.unit)} | {_num(r.difference, r.unit, True)} | "
                   f"{_num(r.difference_pct, '%', True)} |")
    return out


def markdown(title: str, intro: Sequence[str], rows: Sequence[Comparison],
             figures: Sequence[FigureLink], commands: Sequence[str],
             notes: Sequence[str] = (), lead: str | None = None) -> str:
    """The whole page; the group ``lead`` (if any) opens it, before the introduction."""
    lines = [f"# {title}", ""]
    if lead is not None:
        lines += [f"## {lead}", "", *table([r for r in rows if r.group == lead]), ""]
    lines += [*intro, ""]
    groups: list[str] = []
    for r in rows:
        if r.group not in groups and r.group != lead:
            groups.append(r.group)
    for g in groups:
        lines += [f"## {g}", "", *table([r for r in rows if r.group == g]), ""]
    if notes:
        lines += ["## Notes", "", *[f"- {n}" for n in notes], ""]
    lines += ["## Figures", ""]
    for f in figures:
        lines += [f"### {f.caption}", "", f"[![{f.caption}]({f.file})]({f.file})", ""]
    lines += ["## Reproducing the numbers", "",
              "Every sweep of this report is one of these commands (same points):", "",
              "```", *commands, "```", ""]
    return "\n".join(lines)


def write_json(path: Path, meta: dict[str, object], rows: Sequence[Comparison],
               figures: Sequence[FigureLink]) -> None:
    """``report.json``: the same values for programs."""
    payload = {**meta, "rows": [r.as_dict() for r in rows],
               "figures": [{"file": f.file, "caption": f.caption} for f in figures]}
    path.write_text(json.dumps(payload, indent=1) + "\n", encoding="utf-8")
