"""Parameter types of the command table and the conversion of tokens to typed values.

Each type turns one lexed token into a Python value, or raises :class:`ScpiError`:
-104 for the wrong kind of data (a string, block data, a number where a keyword is
expected, a suffix of the wrong quantity), -222 for a number outside the range,
-223 for a keyword longer than the 12 characters IEEE 488.2 allows, -224 for an
unknown keyword.
"""

from __future__ import annotations

import decimal
import enum
import sys
from dataclasses import dataclass
from decimal import Decimal

from usmdrive.protocol.errors import ErrorCode, ScpiError
from usmdrive.protocol.lexer import NumberToken, Token, WordToken
from usmdrive.protocol.mnemonics import Mnemonic
from usmdrive.protocol.units import Unit

#: longest character program data, IEEE 488.2 section 7.7.1
MAX_KEYWORD = 12


class Limit(enum.Enum):
    """The numeric keywords: ``MINimum``, ``MAXimum``, ``DEFault`` (the ``*RST`` value)."""

    MIN = "MIN"
    MAX = "MAX"
    DEF = "DEF"


_LIMIT_WORDS = (
    (Mnemonic.parse("MINimum"), Limit.MIN),
    (Mnemonic.parse("MAXimum"), Limit.MAX),
    (Mnemonic.parse("DEFault"), Limit.DEF),
)


#: decimal scaling by a suffix: 28 digits (more than a double holds), any exponent the
#: lexer lets through, and no traps (an overflow is Infinity, out of every range)
_SCALING = decimal.Context(prec=28, Emax=decimal.MAX_EMAX, Emin=decimal.MIN_EMIN, traps=[])


def _error(code: ErrorCode, detail: str) -> ScpiError:
    return ScpiError(int(code), detail=detail)


def _keyword(token: WordToken) -> str:
    if len(token.text) > MAX_KEYWORD:
        raise _error(ErrorCode.TOO_MUCH_DATA, f"keyword {token.text!r} longer than {MAX_KEYWORD}")
    return token.text


def _wrong_type(token: Token, expected: str) -> ScpiError:
    return _error(ErrorCode.DATA_TYPE_ERROR, f"{type(token).__name__} where {expected} expected")


@dataclass(frozen=True)
class NumericParam:
    """A number in a range, with an optional unit.

    Attributes
    ----------
    unit : Unit or None
        Accepted suffixes (None: dimensionless, no suffix allowed).
    low, high : float
        Admissible range in the base unit; closed unless ``low_open``.
    low_open : bool
        Whether ``low`` itself is excluded (then ``MIN`` is not defined).
    default : float or None
        The ``*RST`` value, what ``DEF`` stands for (None: ``DEF`` not defined).
    integer : bool
        Round to an integer (IEEE 488.2 NR1 data such as ``*ESE``).
    """

    unit: Unit | None
    low: float
    high: float
    low_open: bool = False
    default: float | None = None
    integer: bool = False

    def limit(self, which: Limit) -> float | int:
        """The value ``MIN``, ``MAX`` or ``DEF`` stands for."""
        value: float | None
        if which is Limit.MIN:
            value = None if self.low_open else self.low
        elif which is Limit.MAX:
            value = self.high
        else:
            value = self.default
        if value is None:
            raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"{which.value} is not defined here")
        return int(value) if self.integer else float(value)

    @property
    def resolution(self) -> float:
        """The smallest magnitude the setting holds apart from 0, in the base unit.

        One part in 2**52 of the largest magnitude of the range: a setting is held to a
        double's precision at its full scale, and a value below that quantises to 0 as
        the register would (a subnormal set point would reach the drive otherwise).
        """
        return sys.float_info.epsilon * max(abs(self.low), abs(self.high))

    def convert(self, token: Token) -> float | int:
        """The token as a number in the base unit, range-checked."""
        if isinstance(token, WordToken):
            word = _keyword(token)
            for mnemonic, which in _LIMIT_WORDS:
                if mnemonic.matches(word):
                    return self.limit(which)
            raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"unknown keyword {word!r}")
        if not isinstance(token, NumberToken):
            raise _wrong_type(token, "a number")
        exact = self._scaled(token)
        if self.integer:
            # NR1 data: rounded half up in decimal (a float would round 255.4999...9 to
            # 255.5 first) and range-checked before int() (1E+999999999 is a valid number).
            whole = exact.to_integral_value(
                rounding=decimal.ROUND_HALF_UP if exact >= 0 else decimal.ROUND_HALF_DOWN
            )
            if not self._admits(whole):
                raise _error(ErrorCode.DATA_OUT_OF_RANGE, f"{token.text} outside {self.describe()}")
            return int(whole)
        value = float(exact)
        if abs(value) < self.resolution:
            value = 0.0  # also makes -0 plain 0
        if not self._admits(value):
            raise _error(ErrorCode.DATA_OUT_OF_RANGE, f"{token.text} outside {self.describe()}")
        return value

    def _admits(self, value: float | Decimal) -> bool:
        low_ok = self.low < value if self.low_open else self.low <= value
        return low_ok and value <= self.high

    def _scaled(self, token: NumberToken) -> Decimal:
        """The token's value times its suffix's factor (exact without a suffix)."""
        if token.suffix is None:
            return token.value
        found = None if self.unit is None else self.unit.factor(token.suffix)
        if found is None:
            raise _error(ErrorCode.DATA_TYPE_ERROR, f"suffix {token.suffix!r} not accepted")
        return _SCALING.multiply(token.value, found)

    def describe(self) -> str:
        """The range as text, e.g. ``40000..60000 Hz``."""
        unit = f" {self.unit.symbol}" if self.unit is not None else ""
        return f"{'(' if self.low_open else '['}{self.low:g}..{self.high:g}]{unit}"


@dataclass(frozen=True)
class BooleanParam:
    """``ON|OFF|1|0``; as in SCPI-99 a number that rounds to 0 is OFF, any other is ON."""

    def convert(self, token: Token) -> bool:
        """The token as a bool."""
        if isinstance(token, WordToken):
            word = _keyword(token)
            if word in ("ON", "OFF"):
                return word == "ON"
            raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"{word!r} is not ON or OFF")
        if isinstance(token, NumberToken):
            if token.suffix is not None:
                raise _error(ErrorCode.DATA_TYPE_ERROR, "a boolean takes no suffix")
            # Compare instead of rounding: a huge exponent must not build a huge int.
            # copy_abs, unlike abs(), applies no context: an exponent beyond the
            # context's limit (1E+999999999) would raise decimal.Overflow.
            return token.value.copy_abs() >= Decimal("0.5")
        raise _wrong_type(token, "a boolean")

    def describe(self) -> str:
        """The accepted values as text."""
        return "ON|OFF|1|0"


@dataclass(frozen=True)
class ChoiceParam:
    """One keyword out of a set, each with a short and long form, mapped to an Enum member.

    Attributes
    ----------
    keywords : tuple of (Mnemonic, Enum)
        The accepted spellings and what they stand for.
    """

    keywords: tuple[tuple[Mnemonic, enum.Enum], ...]

    @classmethod
    def of(cls, enum_type: type[enum.Enum], **spellings: str) -> ChoiceParam:
        """Build from member name -> SCPI spelling, e.g. ``of(Mode, STAT="STATor")``."""
        return cls(tuple((Mnemonic.parse(s), enum_type[name]) for name, s in spellings.items()))

    def convert(self, token: Token) -> enum.Enum:
        """The token as the Enum member it names."""
        if not isinstance(token, WordToken):
            raise _wrong_type(token, "a keyword")
        word = _keyword(token)
        for mnemonic, member in self.keywords:
            if mnemonic.matches(word):
                return member
        raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"{word!r} is not {self.describe()}")

    def describe(self) -> str:
        """The accepted keywords as text, e.g. ``STATor|ROTor``."""
        return "|".join(m.spelled() for m, _ in self.keywords)


ParamSpec = NumericParam | BooleanParam | ChoiceParam

#: the optional argument of a numeric setting's query: ``FREQ? MAX``
LIMIT_QUERY = ChoiceParam(_LIMIT_WORDS)
