"""Reply formatting: Python values to SCPI response data.

ints as ints, booleans ``1``/``0``, enums by their short form in upper case, floats as
the shortest text that reads back to the same float (``47505.93824228028``),
non-finite floats as SCPI's ``9.9e37`` (``-9.9e37``; NaN ``9.91e37``), strings as
they are (they must be printable ASCII), tuples as comma-separated lists.

The replies to the queries of one line form one response message (IEEE 488.2
section 8.4): the response units in order, separated by ``;``, one LF at the end.
"""

from __future__ import annotations

import enum
import math
import numbers

import numpy as np

#: SCPI-99 representation of +infinity; -infinity is its negative
SCPI_INFINITY = "9.9e37"
#: SCPI-99 representation of not-a-number
SCPI_NAN = "9.91e37"
#: IEEE 488.2 response message unit separator
UNIT_SEPARATOR = ";"
#: IEEE 488.2 response message terminator (the contract's line end)
RESPONSE_TERMINATOR = "\n"


def format_float(value: float) -> str:
    """Shortest round-trip decimal text; SCPI's 9.9e37 for non-finite values."""
    value = float(value)
    if math.isnan(value):
        return SCPI_NAN
    if math.isinf(value):
        return SCPI_INFINITY if value > 0 else "-" + SCPI_INFINITY
    return repr(value)


def format_reply(value: object) -> str:
    """The reply text (without LF) for a query's value.

    Raises
    ------
    TypeError
        For a value of a type with no SCPI form (None, a dict, ...).
    ValueError
        For a string that is not printable ASCII (it would break the line framing), or
        with a ``;`` outside a quoted string (it would split the response unit).
    """
    if type(value) is float:  # the common reply, ahead of the abstract-class checks
        return format_float(value)
    if isinstance(value, enum.Enum):
        return str(value.value).upper()
    if isinstance(value, bool | np.bool_):
        return "1" if value else "0"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        return format_float(float(value))
    if isinstance(value, str):
        # isprintable() on ASCII text is exactly " " to "~" (TAB is not printable)
        if not (value.isascii() and value.isprintable()):
            raise ValueError(f"reply is not printable ASCII: {value!r}")
        if any(UNIT_SEPARATOR in part for part in value.replace('""', "").split('"')[::2]):
            # outside quoted strings a ';' would split the unit in two
            raise ValueError(f"reply holds the unit separator outside a string: {value!r}")
        return value
    if isinstance(value, tuple) and value:
        return ",".join(format_reply(v) for v in value)
    raise TypeError(f"no SCPI reply form for {type(value).__name__}")


def format_error(code: int, text: str) -> str:
    """An error queue entry as SCPI sends it: ``-113,"Undefined header"``."""
    return f'{int(code)},"{text.replace(chr(34), chr(34) * 2)}"'


def format_response_message(units: list[str]) -> bytes:
    """The response message of one line: its query replies joined by ``;``, then LF.

    Parameters
    ----------
    units : list of str
        The reply text of every query of the line that produced a value, in order.

    Returns
    -------
    bytes
        ``b""`` when there is no unit (a line without a query, or whose every query
        errored, sends nothing), else ``b"unit;unit;...\\n"``.
    """
    if not units:
        return b""
    return (UNIT_SEPARATOR.join(units) + RESPONSE_TERMINATOR).encode("ascii")
