"""PROTOCOL.md documents every command of the table, every error code and the session."""

from __future__ import annotations

import re
from pathlib import Path

from protocol_fakes import FakeInstrument

from usmdrive.modes import Mode
from usmdrive.protocol import COMMAND_TABLE, CommandId, Interpreter
from usmdrive.protocol.errors import STANDARD_TEXT

DOC = Path(__file__).resolve().parents[2] / "PROTOCOL.md"


def test_every_command_header_is_documented() -> None:
    text = DOC.read_text()
    for spec in COMMAND_TABLE:
        assert f"`{spec.header.text}`" in text, spec.header.text


def test_every_error_code_is_documented_with_its_text() -> None:
    text = DOC.read_text()
    for code, message in STANDARD_TEXT.items():
        if code:
            assert re.search(rf"\| {code} \| {message} \|", text), (code, message)


def test_device_specific_section_lists_the_firmware_codes() -> None:
    from usmdrive.firmware_model.errors import TEXT

    text = DOC.read_text()
    section = text[text.index("### 8.3 Device-specific errors") :]
    for code, message in TEXT.items():
        assert f"| {int(code)} | {message} |" in section


def test_example_session_replays() -> None:
    instrument = FakeInstrument()
    instrument.replies = {
        CommandId.IDN: "manufacturer,model,serial,version",
        CommandId.FREQ: 47505.93824228029,
        CommandId.MEAS_SPE: 48.1,
        CommandId.MEAS_TORQ: 0.0,
        CommandId.MODE: Mode.DUAL,
        CommandId.SYST_TIME: 1.0,
    }
    interp = Interpreter(instrument)
    text = DOC.read_text()
    session = text[text.index("## 9. Example session") : text.index("## 10.")]
    sent = [ln.strip()[2:] for ln in session.splitlines() if ln.strip().startswith("> ")]
    expected = [ln.strip()[2:] for ln in session.splitlines() if ln.strip().startswith("< ")]
    got: list[str] = []
    for line in sent:
        reply = interp.feed(line.encode() + b"\n")
        assert reply.count(b"\n") <= 1  # at most one response message per line
        got.extend(reply.decode().splitlines())
    assert got == expected
