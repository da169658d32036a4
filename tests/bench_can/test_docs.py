"""docs/can.md: the can.viewer decode strings it gives agree with the DBC."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from can.viewer import CanViewer, _parse_viewer_args
from numpy.testing import assert_allclose

from usmdrive.bench.can import SPEED, STATUS, TEMPS, TORQUE, decode, encode

DOC = Path(__file__).resolve().parents[2] / "docs" / "can.md"


def _viewer_structs():
    text = DOC.read_text(encoding="utf-8")
    block = text[text.index("python -m can.viewer"):]
    block = block[:block.index("\n\n")]
    strings = re.findall(r'"([0-9a-f]+:[^"]+)"', block)
    assert len(strings) == 4
    _, structs = _parse_viewer_args(["-i", "virtual", "-d", *strings])
    return structs


@pytest.mark.parametrize("name, values", [
    (SPEED, {"Speed": -26.61}),
    (TORQUE, {"Torque": 0.3012, "Brake": 0.35, "Power": 0.747}),
    (TEMPS, {"StatorTemp": 25.19, "RotorTemp": -3.5, "AmbientTemp": 31.0}),
])
def test_viewer_decode_strings_give_the_dbc_values(database, name: str, values) -> None:
    structs = _viewer_structs()
    frame = encode(database, name, values)
    shown = CanViewer.unpack_data(frame.arbitration_id, structs, bytes(frame.data))
    _, decoded = decode(database, frame)
    assert_allclose(shown, list(decoded.values()), atol=1e-9)
    assert_allclose(shown, list(values.values()), atol=1e-4)


def test_viewer_shows_status_counters_and_the_flags_byte(database) -> None:
    structs = _viewer_structs()
    values = {"AliveCounter": 7, "BrakeAccepted": 300, "BrakeRejected": 2,
              "FramesMalformed": 1, "OutputOn": 1, "SupplyOn": 1, "Tripped": 0,
              "LastBrakeRejected": 1}
    frame = encode(database, STATUS, values)
    shown = CanViewer.unpack_data(frame.arbitration_id, structs, bytes(frame.data))
    assert shown == [7, 300, 2, 1, 0b1011]
