"""SCPI suffix units: which suffixes each quantity accepts and their multipliers.

A suffix follows a number, with or without white space: ``47.5kHz``, ``47.5 KHZ``,
``100 MS``. SCPI prefixes: ``M`` is milli, ``MA`` is mega, ``K`` kilo, ``U`` micro;
``MHZ`` is the SCPI exception meaning megahertz. Scaling is done in decimal so
``47.51kHz`` is exactly 47510 Hz.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from decimal import Decimal
from types import MappingProxyType


@dataclass(frozen=True)
class Unit:
    """A quantity's unit on the wire.

    Attributes
    ----------
    symbol : str
        Human-readable base unit (``Hz``).
    suffixes : mapping of str to Decimal
        Accepted suffix, upper case -> factor to the base unit.
    """

    symbol: str
    suffixes: MappingProxyType[str, Decimal]

    def factor(self, suffix: str) -> Decimal | None:
        """Multiplier for ``suffix`` (any case), or None if the suffix is not accepted."""
        return self.suffixes.get(suffix.upper())


def _unit(symbol: str, **suffixes: Decimal) -> Unit:
    return Unit(symbol=symbol, suffixes=MappingProxyType(dict(suffixes)))


HERTZ = _unit("Hz", HZ=Decimal(1), KHZ=Decimal("1e3"), MHZ=Decimal("1e6"), MAHZ=Decimal("1e6"))
DEGREE = _unit("deg", DEG=Decimal(1), RAD=Decimal(repr(180.0 / math.pi)))
VOLT_PP = _unit("Vpp", V=Decimal(1), MV=Decimal("1e-3"), KV=Decimal("1e3"))
NEWTON_METRE = _unit("N*m", NM=Decimal(1), MNM=Decimal("1e-3"))
SECOND = _unit("s", S=Decimal(1), MS=Decimal("1e-3"), US=Decimal("1e-6"))

