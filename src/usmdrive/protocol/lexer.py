"""Split one line of text into program message units: header plus parameter tokens.

Grammar (a subset of IEEE 488.2 / SCPI-99)::

    line     := [unit (";" unit)*] [";"]
    unit     := ws* header ["?"] [ws+ [param (ws* "," ws* param)*]] ws*
    header   := "*" letters | [":"] mnemonic (":" mnemonic)*
    mnemonic := letter (letter | digit | "_")*
    param    := number [ws* suffix] | "#H" hex | "#Q" octal | "#B" binary
              | word | 'string' | "string" | "#" digit ... (block data)

A query header followed directly by the start of a new header (``FREQ?*IDN?``,
``MEAS:SPE?SYST:TIME?``) interrupts the query: the lexer emits -410 in its place and
lexes the new header as the next unit. Errors are emitted in stream order, in place
of the unit they concern; lexing resumes at the next ``;``.
"""

from __future__ import annotations

import decimal
import re
from dataclasses import dataclass
from decimal import Decimal
from types import MappingProxyType

from usmdrive.protocol.errors import ErrorCode, ScpiError

_WS = " \t"
#: characters allowed outside quoted strings
_ALLOWED_OUTSIDE_STRINGS = frozenset(
    "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789_:*?;,.+-#'\" \t"
)
_HEADER_CHARS = re.compile(r"[A-Za-z0-9_:*]*")
_MNEMONIC = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_COMMON = re.compile(r"\*[A-Za-z]+")
_NUMBER = re.compile(
    r"(?P<mantissa>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)(?:[ \t]*(?P<suffix>[A-Za-z]+))?"
)
_NON_DECIMAL = re.compile(r"#(?:(?P<h>[Hh][0-9A-Fa-f]+)|(?P<q>[Qq][0-7]+)|(?P<b>[Bb][01]+))")
_BASES = MappingProxyType({"h": 16, "q": 8, "b": 2})
_WORD = re.compile(r"[A-Za-z][A-Za-z0-9_]*")
_STRING = re.compile(r"'(?:[^']|'')*'|\"(?:[^\"]|\"\")*\"")


@dataclass(frozen=True)
class NumberToken:
    """Decimal numeric (or ``#H``/``#Q``/``#B``) program data, with its suffix."""

    value: Decimal
    suffix: str | None
    text: str


@dataclass(frozen=True)
class WordToken:
    """Character program data (a keyword such as ``ON``, ``STAT``, ``MAX``), upper case."""

    text: str


@dataclass(frozen=True)
class StringToken:
    """A quoted string, quotes removed and doubled quotes undone."""

    text: str


@dataclass(frozen=True)
class BlockToken:
    """Arbitrary block program data (``#...``); no command takes it."""

    text: str


Token = NumberToken | WordToken | StringToken | BlockToken


@dataclass(frozen=True)
class Header:
    """A command header as typed.

    Attributes
    ----------
    words : tuple of str
        The mnemonics, upper case (for a common command, the name without ``*``).
    common : bool
        ``*`` command.
    absolute : bool
        Typed with a leading ``:`` (resolved from the root, not the current path).
    query : bool
        Ends in ``?``.
    """

    words: tuple[str, ...]
    common: bool
    absolute: bool
    query: bool


@dataclass(frozen=True)
class ProgramUnit:
    """One command of a line: its header and its parameter tokens."""

    header: Header
    params: tuple[Token, ...]


def _error(code: ErrorCode, detail: str) -> ScpiError:
    return ScpiError(int(code), detail=detail)


def _split_outside_quotes(text: str, sep: str) -> list[str]:
    """Split at ``sep`` where it is not inside a quoted string."""
    parts: list[str] = []
    quote = ""
    start = 0
    for i, c in enumerate(text):
        if quote:
            if c == quote:
                quote = ""
        elif c in "'\"":
            quote = c
        elif c == sep:
            parts.append(text[start:i])
            start = i + 1
    parts.append(text[start:])
    return parts


def _has_invalid_character(segment: str) -> bool:
    quote = ""
    for c in segment:
        if quote:
            if c == quote:
                quote = ""
        elif c in "'\"":
            quote = c
        elif c not in _ALLOWED_OUTSIDE_STRINGS:
            return True
    return False


def lex_line(text: str) -> tuple[ProgramUnit | ScpiError, ...]:
    """Lex one line (without its terminator) into units and errors, in order."""
    segments = _split_outside_quotes(text, ";")
    if not segments[-1].strip(_WS):
        # A trailing ";" (or an empty line) is accepted and ends nothing.
        segments.pop()
    items: list[ProgramUnit | ScpiError] = []
    for segment in segments:
        if _has_invalid_character(segment):
            items.append(_error(ErrorCode.INVALID_CHARACTER, f"in {segment.strip()!r}"))
            continue
        items.extend(_lex_segment(segment))
    return tuple(items)


def _lex_segment(segment: str) -> list[ProgramUnit | ScpiError]:
    """Lex the text between two ``;``: one unit, or several after interrupted queries."""
    items: list[ProgramUnit | ScpiError] = []
    pos = 0
    while True:
        while pos < len(segment) and segment[pos] in _WS:
            pos += 1
        if pos == len(segment):
            if not items:
                items.append(_error(ErrorCode.SYNTAX_ERROR, "empty command between ';'"))
            return items
        end = _HEADER_CHARS.match(segment, pos).end()  # type: ignore[union-attr]
        typed = segment[pos:end]
        query = end < len(segment) and segment[end] == "?"
        if query:
            end += 1
        if end == len(segment) or segment[end] in _WS:
            try:
                header = _parse_header(typed, query)
                params = _lex_params(segment[end:])
            except ScpiError as exc:
                items.append(exc)
            else:
                items.append(ProgramUnit(header, params))
            return items
        nxt = segment[end]
        if query and (nxt.isalpha() or nxt in ":*"):
            items.append(_error(ErrorCode.QUERY_INTERRUPTED, f"{typed}? cut off by a new header"))
            pos = end
            continue
        items.append(_error(ErrorCode.SYNTAX_ERROR, f"unexpected {nxt!r} after header {typed!r}"))
        return items


def _parse_header(typed: str, query: bool) -> Header:
    if typed.startswith("*"):
        if not _COMMON.fullmatch(typed):
            raise _error(ErrorCode.SYNTAX_ERROR, f"bad common command header {typed!r}")
        return Header((typed[1:].upper(),), common=True, absolute=False, query=query)
    absolute = typed.startswith(":")
    body = typed[1:] if absolute else typed
    words = body.split(":")
    if not all(_MNEMONIC.fullmatch(w) for w in words):
        raise _error(ErrorCode.SYNTAX_ERROR, f"bad header {typed!r}")
    return Header(tuple(w.upper() for w in words), common=False, absolute=absolute, query=query)


def _lex_params(rest: str) -> tuple[Token, ...]:
    if not rest.strip(_WS):
        return ()
    raw = [p.strip(_WS) for p in _split_outside_quotes(rest, ",")]
    if not all(raw):
        raise _error(ErrorCode.SYNTAX_ERROR, f"empty parameter in {rest.strip()!r}")
    return tuple(_token(p) for p in raw)


def _decimal(mantissa: str) -> Decimal:
    """The value of a decimal numeric, saturating an exponent Decimal cannot hold."""
    try:
        return Decimal(mantissa)
    except decimal.InvalidOperation:
        # Only an exponent beyond Decimal's limits gets here (the syntax is checked).
        exponent = mantissa.lower().rpartition("e")[2]
        if exponent.startswith("-"):
            return Decimal(0)
        return Decimal("-Infinity") if mantissa.startswith("-") else Decimal("Infinity")


def lex_parameter(text: str) -> Token:
    """Lex one parameter as the host port does (white space around it ignored).

    Raises
    ------
    ScpiError
        -102 for text that is no parameter (an empty one, a bad number or string).
    """
    stripped = text.strip(_WS)
    if not stripped:
        raise _error(ErrorCode.SYNTAX_ERROR, "empty parameter")
    return _token(stripped)


def _token(text: str) -> Token:
    if text[0] in "'\"":
        if not _STRING.fullmatch(text):
            raise _error(ErrorCode.SYNTAX_ERROR, f"bad string {text!r}")
        quote = text[0]
        return StringToken(text[1:-1].replace(quote * 2, quote))
    if text[0] == "#":
        m = _NON_DECIMAL.fullmatch(text)
        if m is not None:
            kind = next(k for k in "hqb" if m.group(k))
            return NumberToken(Decimal(int(m.group(kind)[1:], _BASES[kind])), None, text)
        if len(text) > 1 and text[1].isdigit():
            return BlockToken(text)
        raise _error(ErrorCode.SYNTAX_ERROR, f"bad non-decimal number {text!r}")
    m = _NUMBER.fullmatch(text)
    if m is not None:
        suffix = m.group("suffix")
        value = _decimal(m.group("mantissa"))
        return NumberToken(value, suffix.upper() if suffix else None, text)
    if _WORD.fullmatch(text):
        return WordToken(text.upper())
    raise _error(ErrorCode.SYNTAX_ERROR, f"bad parameter {text!r}")
