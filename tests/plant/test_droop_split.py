"""tools/droop_split.py: each curve's speed split into crest speed and slip."""

from __future__ import annotations

import re

import pytest
from tests.tool_module import load_tool

ROW = re.compile(r"speed +([\d.]+) rpm, crest +([\d.]+) rpm, slip +(-?[\d.]+) rpm")


def test_the_split_adds_up_and_the_vibrations_sag_under_load(
    capsys: pytest.CaptureFixture[str],
) -> None:
    tool = load_tool("droop_split")
    assert tool.main([]) == 0
    blocks = capsys.readouterr().out.split(" kHz\n")
    rows = [[tuple(map(float, m)) for m in ROW.findall(b)] for b in blocks[1:]]
    assert [len(r) for r in rows] == [5, 5, 5, 5]
    for curve in rows:
        for speed, crest, slip in curve:
            assert speed + slip == pytest.approx(crest, abs=0.016)  # three 2-decimal roundings
            assert 0.0 < speed < crest
        speeds = [r[0] for r in curve]
        crests = [r[1] for r in curve]
        assert speeds == sorted(speeds, reverse=True)
        assert crests == sorted(crests, reverse=True)  # the sag
