"""tools/passive_vibrator.py: the undriven vibrator's share the model leaves out."""

from __future__ import annotations

import re

import pytest
from tests.tool_module import load_tool

from usmdrive import params

ROW = re.compile(
    r"F1 +([\d.]+) N, k_zone ([\d.e+]+) N/m \(([\d.]+) \|Z\|\), xi ([\d.]+) um, "
    r"F1/\|Z\| ([\d.]+) um, c_contact +([\d.]+) N\*s/m, drag +([\d.]+) rpm"
)
HEAD = re.compile(r"undriven \|Z\| ([\d.e+]+) N/m")


def test_the_estimates_are_consistent_and_the_drag_grows_with_the_load(
    capsys: pytest.CaptureFixture[str],
) -> None:
    tool = load_tool("passive_vibrator")
    preload = params.load(None).plant.contact.preload_n  # N
    assert tool.main([]) == 0
    out = capsys.readouterr().out
    heads = [float(z) for z in HEAD.findall(out)]
    blocks = [[tuple(map(float, m)) for m in ROW.findall(b)] for b in out.split(" kHz,")[1:]]
    assert len(heads) == 2 and [len(b) for b in blocks] == [5, 5]
    for z, rows in zip(heads, blocks, strict=True):
        for f1, k_zone, ratio, xi, moved, _, _ in rows:
            assert ratio == pytest.approx(k_zone / z, abs=0.02)  # all three rounded
            assert f1 == pytest.approx(k_zone * xi * 1e-6, rel=0.01)
            assert moved == pytest.approx(f1 / z * 1e6, rel=0.01)
            # a narrow zone concentrates the preload at the crest: F1 is most of it
            assert 0.8 * preload < f1 < preload
        damping = [r[5] for r in rows]
        drags = [r[6] for r in rows]
        assert damping == sorted(damping) and drags == sorted(drags)  # more load, more drag
        assert 0.0 < drags[0] < drags[-1]
