"""From one line of text to commands: header lookup with the SCPI header-path rule.

The path rule (SCPI-99 section 6.2.4): each line starts at the root. After ``;`` a
header without a leading ``:`` is resolved relative to the node of the previous
command as typed (its mnemonics less the last one): ``SOUR:FREQ 47000;PHAS 10`` sets
``SOUR:PHAS``, ``MEAS:SPE?;TORQ?`` asks ``MEAS:TORQ?``. A leading ``:`` resolves from
the root (``MEAS:SPE?;:FREQ?``). Common ``*`` commands neither use nor change the
path. A unit that fails leaves the path as it was, unless its header was valid.
"""

from __future__ import annotations

from usmdrive.protocol.commands import Command, CommandSpec, find_spec
from usmdrive.protocol.errors import ErrorCode, ScpiError
from usmdrive.protocol.lexer import ProgramUnit, Token, lex_line

#: lines parsed lately that parsed without an error, and their commands
_PARSED: dict[str, tuple[Command, ...]] = {}
#: lines kept in :data:`_PARSED`: a host repeats a handful of query lines
PARSED_LINES_KEPT = 256


def parse_line(text: str) -> tuple[Command | ScpiError, ...]:
    """Parse one line (terminator removed) into commands and errors, in order.

    Errors are returned, not raised, in the place of the unit they concern, so the
    caller can push them onto the error queue in stream order.

    A line depends only on its text and commands are immutable, so the commands of
    the lines parsed lately are kept and given again (a line with an error is parsed
    afresh each time: its errors are exception objects raised and caught anew).
    """
    parsed = _PARSED.get(text)
    if parsed is not None:
        return parsed
    items = _parse(text)
    if not any(isinstance(item, ScpiError) for item in items):
        if len(_PARSED) >= PARSED_LINES_KEPT:
            # all go at once: one call, safe with interpreters on other threads, and
            # a host's few lines are back after one parse each
            _PARSED.clear()
        _PARSED[text] = items  # type: ignore[assignment]
    return items


def _parse(text: str) -> tuple[Command | ScpiError, ...]:
    path: tuple[str, ...] = ()
    items: list[Command | ScpiError] = []
    for unit in lex_line(text):
        if isinstance(unit, ScpiError):
            items.append(unit)
            continue
        header = unit.header
        words = header.words if header.common or header.absolute else path + header.words
        spec = find_spec(words, common=header.common)
        if spec is None:
            items.append(
                ScpiError(int(ErrorCode.UNDEFINED_HEADER), detail=f"no command {':'.join(words)}")
            )
            continue
        if not header.common:
            path = words[:-1]
        try:
            items.append(_command(spec, unit))
        except ScpiError as exc:
            items.append(exc)
    return tuple(items)


def _command(spec: CommandSpec, unit: ProgramUnit) -> Command:
    query = unit.header.query
    params: tuple[Token, ...] = unit.params
    name = spec.header.text
    if query and not spec.can_query:
        raise ScpiError(int(ErrorCode.COMMAND_ERROR), detail=f"{name} has no query form")
    if not query and not spec.can_set:
        raise ScpiError(int(ErrorCode.COMMAND_ERROR), detail=f"{name} is a query only")
    expected = spec.query_param if query else spec.param
    if not params:
        if expected is not None and not query:
            raise ScpiError(int(ErrorCode.MISSING_PARAMETER), detail=f"{name} needs a value")
        return Command(spec.id, query)
    if expected is None or len(params) > 1:
        raise ScpiError(int(ErrorCode.PARAMETER_NOT_ALLOWED), detail=f"{name}: too many")
    return Command(spec.id, query, (expected.convert(params[0]),))
