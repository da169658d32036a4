"""Parsing reply lines of the drive's SCPI protocol; pure functions over strings."""

from __future__ import annotations

import re
from typing import NamedTuple

from usmdrive.host.errors import DriveProtocolError

#: `<int>,"<text>"`, the form of every SYSTem:ERRor? reply (SCPI doubles inner quotes)
_ERROR_REPLY = re.compile(r'^\s*([+-]?\d+)\s*,\s*"((?:[^"]|"")*)"\s*$')

#: SCPI's stand-in for a non-finite number (infinity, not-a-number)
SCPI_NOT_A_NUMBER = 9.9e37


class Identity(NamedTuple):
    """The four fields of an ``*IDN?`` reply."""

    manufacturer: str
    model: str
    serial: str
    version: str


def parse_error_reply(line: str) -> tuple[int, str] | None:
    """``(code, text)`` if ``line`` is an error-queue reply, else None."""
    match = _ERROR_REPLY.match(line)
    if match is None:
        return None
    return int(match.group(1)), match.group(2).replace('""', '"')


def split_units(message: str) -> list[str]:
    """The response units of one response message (IEEE 488.2 section 8.4).

    Units are separated by ``;``; a ``;`` inside a quoted string (``"..."``, with
    doubled quotes inside) belongs to the string. An empty message has no unit.
    """
    if not message:
        return []
    units, start, quoted = [], 0, False
    for i, char in enumerate(message):
        if char == '"':
            quoted = not quoted  # a doubled quote toggles twice: still inside
        elif char == ";" and not quoted:
            units.append(message[start:i])
            start = i + 1
    units.append(message[start:])
    return units


def parse_float(line: str) -> float:
    """A number reply (decimal or scientific); 9.9e37 is SCPI for non-finite."""
    try:
        return float(line)
    except ValueError as exc:
        raise DriveProtocolError(f"expected a number, got {line!r}") from exc


def parse_int(line: str) -> int:
    """An integer reply (status bytes, counters)."""
    try:
        return int(line)
    except ValueError:
        value = parse_float(line)
        if not value.is_integer():
            raise DriveProtocolError(f"expected an integer, got {line!r}") from None
        return int(value)


def parse_bool(line: str) -> bool:
    """A boolean reply, ``1`` or ``0``."""
    text = line.strip()
    if text == "1":
        return True
    if text == "0":
        return False
    raise DriveProtocolError(f"expected 1 or 0, got {line!r}")


def parse_identity(line: str) -> Identity:
    """An ``*IDN?`` reply: ``manufacturer,model,serial,version``."""
    fields = [f.strip() for f in line.split(",", 3)]
    if len(fields) != 4:
        raise DriveProtocolError(f"expected 4 comma-separated identity fields, got {line!r}")
    return Identity(*fields)
