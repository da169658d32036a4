"""Hypothesis strategies for the SCPI protocol: valid and invalid commands, garbage, chunkings.

Every command strategy draws a :class:`ScpiText`: the text of one program message unit
together with what the protocol must make of it — the :class:`~usmdrive.protocol.Command`
the parser produces, or the SCPI error code it pushes. The commands come from the
command table (:data:`usmdrive.protocol.COMMAND_TABLE`), so a new command is fuzzed as
soon as it is in the table. A host's own test suite can use them to drive the emulator
(or a real controller) with the whole grammar of PROTOCOL.md::

    from hypothesis import given
    from usmdrive.testing import strategies as usm

    @given(usm.valid_commands())
    def test_parser_agrees(unit):
        assert parse_line(unit.text) == (unit.command,)

The module needs Hypothesis (``pip install 'usmdrive[test]'``); nothing else in the
package imports it. Spelling variants drawn: short or long mnemonics in any letter
case, optional nodes present or left out, a leading ``:``, white space (spaces and
TABs) between header and parameter, numbers plain, signed, with a trailing or leading
point or in scientific notation, with any accepted suffix (``KHZ``, ``MS``, ``RAD``...)
and the ``MIN``, ``MAX``, ``DEF`` keywords, ``#H``/``#Q``/``#B`` integers, booleans as
keywords or numbers (exponents beyond the decimal context included).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Collection, Sequence
from dataclasses import dataclass
from decimal import Decimal

from hypothesis import strategies as st

from usmdrive.protocol.arguments import (
    MAX_KEYWORD,
    BooleanParam,
    ChoiceParam,
    Limit,
    NumericParam,
    ParamSpec,
)
from usmdrive.protocol.commands import (
    COMMAND_TABLE,
    Command,
    CommandId,
    CommandSpec,
    find_spec,
)
from usmdrive.protocol.errors import ErrorCode
from usmdrive.protocol.mnemonics import HeaderPattern, Mnemonic

__all__ = [
    "ScpiText",
    "chunked",
    "garbage_bytes",
    "garbage_line",
    "header_spelling",
    "invalid_commands",
    "join_units",
    "keyword_spelling",
    "parameter_values",
    "valid_commands",
]

#: white space the grammar allows between header and parameter
_WS = st.text(alphabet=" \t", min_size=1, max_size=3)
#: optional white space (around ``,``, between number and suffix)
_OPT_WS = st.text(alphabet=" \t", max_size=2)
#: printable characters the grammar does not allow outside strings (-101 in a command)
FORBIDDEN_CHARACTERS = "()[]{}<>=!@$%^&|\\/~`"
#: the spelling of the numeric keywords, as the command table defines them
_LIMIT_SPELLING = {Limit.MIN: "MINimum", Limit.MAX: "MAXimum", Limit.DEF: "DEFault"}


@dataclass(frozen=True)
class ScpiText:
    """One program message unit and what the protocol must make of it.

    Attributes
    ----------
    text : str
        The unit as sent, without ``;`` or line terminator.
    command : Command or None
        The command the parser produces (valid units).
    error : int or None
        The SCPI error code the unit pushes (invalid units).
    """

    text: str
    command: Command | None = None
    error: int | None = None

    @property
    def valid(self) -> bool:
        """Whether the unit parses into a command."""
        return self.command is not None


# ------------------------------------------------------------------ spelling
@st.composite
def _cased(draw: st.DrawFn, word: str) -> str:
    """``word`` in a letter case drawn per character (upper, lower or mixed)."""
    style = draw(st.sampled_from(("upper", "lower", "mixed")))
    if style == "upper":
        return word.upper()
    if style == "lower":
        return word.lower()
    flips = draw(st.lists(st.booleans(), min_size=len(word), max_size=len(word)))
    return "".join(c.lower() if f else c.upper() for c, f in zip(word, flips, strict=True))


def keyword_spelling(mnemonic: Mnemonic) -> st.SearchStrategy[str]:
    """The short or the long form of ``mnemonic``, in any letter case."""
    return st.sampled_from(sorted({mnemonic.short, mnemonic.long})).flatmap(_cased)


@st.composite
def header_spelling(draw: st.DrawFn, pattern: HeaderPattern, *, query: bool = False,
                    absolute: bool | None = None) -> str:
    """An accepted spelling of a header (``FREQ``, ``sour:frequency``, ``:SOURce:FREQ?``).

    Parameters
    ----------
    pattern : HeaderPattern
        The command's header.
    query : bool
        Append ``?``.
    absolute : bool or None
        Force (True) or forbid (False) a leading ``:``; None draws it.
    """
    suffix = "?" if query else ""
    if pattern.common:
        return "*" + draw(_cased(pattern.nodes[0].short)) + suffix
    words = [draw(keyword_spelling(node)) for node in pattern.nodes
             if not node.optional or draw(st.booleans())]
    lead = draw(st.booleans()) if absolute is None else absolute
    return (":" if lead else "") + ":".join(words) + suffix


def join_units(units: Sequence[str]) -> str:
    """Join units into one line, each non-common header after the first made absolute.

    The header path rule makes a relative header after ``;`` resolve against the
    previous command's node; a leading ``:`` resolves it from the root, which is what
    the units were drawn for.
    """
    out = []
    for k, text in enumerate(units):
        body = text.lstrip(" \t")
        if k > 0 and not body.startswith((":", "*")):
            text = text[: len(text) - len(body)] + ":" + body
        out.append(text)
    return ";".join(out)


# ----------------------------------------------------------------- numbers
def _number_text(draw: st.DrawFn, mantissa: Decimal) -> str:
    """``mantissa`` written in one of the decimal numeric forms of IEEE 488.2."""
    sign = "-" if mantissa.is_signed() else draw(st.sampled_from(("", "+")))
    magnitude = abs(mantissa)
    form = draw(st.sampled_from(("plain", "exponent", "point")))
    if form == "exponent":
        text = f"{magnitude:e}"
        if draw(st.booleans()):
            text = text.upper()
    else:
        text = f"{magnitude:f}"
        if form == "point":
            if "." not in text:
                text += "."
            elif text.startswith("0."):
                text = text[1:]
    return sign + text


@st.composite
def _scaled_number(draw: st.DrawFn, param: NumericParam, low: float, high: float,
                   ) -> tuple[str, float]:
    """A number whose value in the base unit lies in [low, high], with a suffix or none."""
    suffixes = [None] if param.unit is None else [None, *sorted(param.unit.suffixes)]
    suffix = draw(st.sampled_from(suffixes))
    factor = Decimal(1) if suffix is None else param.unit.suffixes[suffix]  # type: ignore[union-attr]
    places = draw(st.integers(0, 4))
    while True:
        # A narrow range in a large unit (MHZ) needs more decimal places to hold a value.
        quantum = Decimal(1).scaleb(-places)
        lo = (Decimal(repr(low)) / factor).quantize(quantum, rounding="ROUND_CEILING")
        hi = (Decimal(repr(high)) / factor).quantize(quantum, rounding="ROUND_FLOOR")
        if lo <= hi or places >= 12:
            break
        places += 1
    mantissa = draw(st.decimals(min_value=lo, max_value=hi, places=places,
                                allow_nan=False, allow_infinity=False))
    # The same arithmetic the parser does: exact decimal scaling, then one rounding.
    value = float(mantissa * factor)
    text = _number_text(draw, mantissa)
    if suffix is not None:
        text += draw(_OPT_WS) + draw(_cased(suffix))
    return text, value


def _in_range(param: NumericParam, value: float) -> bool:
    if param.integer and math.isfinite(value):
        value = math.floor(value + 0.5)  # NR1 data is rounded half up before the check
    low_ok = param.low < value if param.low_open else param.low <= value
    return low_ok and value <= param.high


@st.composite
def _numeric_value(draw: st.DrawFn, param: NumericParam) -> tuple[str, object]:
    limits = [w for w in Limit if _limit_defined(param, w)]
    kind = draw(st.sampled_from(("number", "keyword", "based") if param.integer
                                else ("number", "number", "keyword")))
    if kind == "keyword" and limits:
        which = draw(st.sampled_from(limits))
        text = draw(keyword_spelling(Mnemonic.parse(_LIMIT_SPELLING[which])))
        return text, param.limit(which)
    if param.integer:
        value = draw(st.integers(int(param.low), int(param.high)))
        if kind == "based":
            base, prefix = draw(st.sampled_from(((16, "H"), (8, "Q"), (2, "B"))))
            digits = {16: f"{value:X}", 8: f"{value:o}", 2: f"{value:b}"}[base]
            return "#" + draw(_cased(prefix)) + draw(_cased(digits)), value
        # Half-up rounding of NR2 data: value - 0.5 rounds up to value.
        frac = draw(st.sampled_from((Decimal(0), Decimal("0.25"), Decimal("-0.5"))))
        mantissa = Decimal(value) + frac
        if not Decimal(param.low) <= mantissa <= Decimal(param.high):
            mantissa = Decimal(value)
        return _number_text(draw, mantissa), value
    text, value = draw(_scaled_number(param, param.low, param.high)
                       .filter(lambda tv: _in_range(param, tv[1])))
    return text, value


def _limit_defined(param: NumericParam, which: Limit) -> bool:
    if which is Limit.MIN:
        return not param.low_open
    if which is Limit.DEF:
        return param.default is not None
    return True


@st.composite
def _boolean_value(draw: st.DrawFn) -> tuple[str, object]:
    kind = draw(st.sampled_from(("keyword", "integer", "decimal")))
    if kind == "keyword":
        on = draw(st.booleans())
        return draw(_cased("ON" if on else "OFF")), on
    if kind == "integer":
        on = draw(st.booleans())
        return ("1" if on else "0"), on
    if draw(st.integers(0, 9)) == 0:
        # Exponents beyond the decimal context's limits: any nonzero number is ON.
        exponent = draw(st.sampled_from(("+999999999", "999999999", "-999999999", "+1000000")))
        sign = draw(st.sampled_from(("", "+", "-")))
        return f"{sign}1E{exponent}", not exponent.startswith("-")
    mantissa = draw(st.decimals(min_value=-3, max_value=3, places=2))
    return _number_text(draw, mantissa), abs(mantissa) >= Decimal("0.5")


@st.composite
def _choice_value(draw: st.DrawFn, param: ChoiceParam) -> tuple[str, object]:
    mnemonic, member = draw(st.sampled_from(param.keywords))
    return draw(keyword_spelling(mnemonic)), member


def parameter_values(param: ParamSpec) -> st.SearchStrategy[tuple[str, object]]:
    """A valid parameter for ``param`` as text, with the value the parser makes of it.

    Numbers are in range after their suffix is applied; the value is in the base unit
    (a float, an int for integer data, a bool, or the Enum member of a keyword).
    """
    if isinstance(param, NumericParam):
        return _numeric_value(param)
    if isinstance(param, BooleanParam):
        return _boolean_value()
    return _choice_value(param)


# ----------------------------------------------------------- valid commands
@st.composite
def _valid_form(draw: st.DrawFn, spec: CommandSpec, query: bool) -> ScpiText:
    header = draw(header_spelling(spec.header, query=query))
    lead = draw(_OPT_WS)
    trail = draw(_OPT_WS)
    param = spec.query_param if query else spec.param
    if param is None or (query and draw(st.booleans())):
        return ScpiText(lead + header + trail, command=Command(spec.id, query))
    text, value = draw(parameter_values(param))
    return ScpiText(lead + header + draw(_WS) + text + trail,
                    command=Command(spec.id, query, (value,)))


def _forms(spec: CommandSpec) -> list[bool]:
    return [q for q, ok in ((False, spec.can_set), (True, spec.can_query)) if ok]


def valid_commands(specs: Sequence[CommandSpec] = COMMAND_TABLE, *,
                   exclude: Collection[CommandId] = (),
                   query: bool | None = None) -> st.SearchStrategy[ScpiText]:
    """Valid program message units of the commands in ``specs``.

    Parameters
    ----------
    specs : sequence of CommandSpec
        Which commands (the whole table by default).
    exclude : collection of CommandId
        Commands to leave out (``SYST:STEP`` costs simulated time, ``*RST`` resets).
    query : bool or None
        Only set forms (False), only queries (True), or both (None).

    Returns
    -------
    SearchStrategy of ScpiText
        With ``command`` set to what the parser must produce.
    """
    by_id = {spec.id: spec for spec in specs}
    # Drawn by (id, form) so the strategy's repr stays short.
    forms = [(spec.id, q) for spec in specs if spec.id not in exclude
             for q in _forms(spec) if query is None or q is query]
    if not forms:
        raise ValueError("no command form left to draw from")
    return st.sampled_from(forms).flatmap(lambda f: _valid_form(by_id[f[0]], f[1]))


# --------------------------------------------------------- invalid commands
def _matches_any(param: ParamSpec, word: str) -> bool:
    if isinstance(param, ChoiceParam):
        return any(m.matches(word) for m, _ in param.keywords)
    if isinstance(param, BooleanParam):
        return word in ("ON", "OFF")
    return any(Mnemonic.parse(s).matches(word) for s in _LIMIT_SPELLING.values())


_LETTERS = st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ", min_size=1, max_size=MAX_KEYWORD)


def _unknown_header(specs: Sequence[CommandSpec]) -> st.SearchStrategy[ScpiText]:
    by_id = {spec.id: spec for spec in specs}

    @st.composite
    def build(draw: st.DrawFn) -> ScpiText:
        spec = by_id[draw(st.sampled_from(list(by_id)))]
        if spec.header.common:
            words = (draw(_LETTERS),)
            header = "*" + words[0]
            common = True
        else:
            nodes = [n for n in spec.header.nodes if not n.optional or draw(st.booleans())]
            k = draw(st.integers(0, len(nodes) - 1))
            node = nodes[k]
            # "Nothing in between": a form between short and long, or one letter more.
            between = [node.long[:j] for j in range(len(node.short) + 1, len(node.long))]
            bad = draw(st.sampled_from([*between, node.long + draw(_LETTERS)[:1]]))
            spelled = [n.short for n in nodes]
            spelled[k] = bad
            words = tuple(spelled)
            header = ":" + ":".join(words)
            common = False
        query = draw(st.booleans())
        if find_spec(words, common=common) is not None:
            header = header + "X"  # still a mnemonic, no longer any command's
        return ScpiText(header + ("?" if query else ""), error=int(ErrorCode.UNDEFINED_HEADER))

    return build()


def _with_param(spec: CommandSpec, param_text: str, code: ErrorCode) -> st.SearchStrategy[ScpiText]:
    return header_spelling(spec.header).map(
        lambda h: ScpiText(f"{h} {param_text}", error=int(code)))


@st.composite
def _out_of_range(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    param = spec.param
    assert isinstance(param, NumericParam)
    span = max(param.high - param.low, 1.0)
    side = draw(st.sampled_from(("low", "high", "huge")))
    if side == "huge":
        text = draw(st.sampled_from(("1e400", "-1e400", "9" * 40, "1E+999999999")))
    elif side == "low":
        if param.low_open:
            low, high = param.low - span, param.low
        else:
            low, high = param.low - span, math.nextafter(param.low, -math.inf) - 1e-6 * span
        text, _ = draw(_scaled_number(param, low, high)
                       .filter(lambda tv: not _in_range(param, tv[1])))
    else:
        text, _ = draw(_scaled_number(param, param.high + 1e-6 * span, param.high + span)
                       .filter(lambda tv: not _in_range(param, tv[1])))
    header = draw(header_spelling(spec.header))
    return ScpiText(f"{header} {text}", error=int(ErrorCode.DATA_OUT_OF_RANGE))


@st.composite
def _bad_keyword(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    param = spec.param
    assert param is not None
    too_long = draw(st.booleans())
    if too_long:
        word = draw(st.text(alphabet="ABCDEFGHIJKLMNOPQRSTUVWXYZ", min_size=MAX_KEYWORD + 1,
                            max_size=MAX_KEYWORD + 8))
        code = ErrorCode.TOO_MUCH_DATA
    else:
        word = draw(_LETTERS.filter(lambda w: not _matches_any(param, w)))
        if isinstance(param, NumericParam):
            # MIN or DEF where the command does not define them are just as illegal.
            undefined = [_LIMIT_SPELLING[w].upper() for w in Limit
                         if not _limit_defined(param, w)]
            word = draw(st.sampled_from([word, *undefined]))
        code = ErrorCode.ILLEGAL_PARAMETER_VALUE
    header = draw(header_spelling(spec.header))
    return ScpiText(f"{header} {draw(_cased(word))}", error=int(code))


@st.composite
def _wrong_type(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    param = spec.param
    assert param is not None
    options = ["'text'", '"text"', "#15hello"]
    if isinstance(param, ChoiceParam):
        options += ["1", "2.5", "-3e2"]
    if isinstance(param, BooleanParam):
        options += ["1 V", "0 HZ"]
    if isinstance(param, NumericParam):
        foreign = "FOO" if param.unit is None else next(
            (s for s in ("DEG", "HZ", "S", "NM", "V") if s not in param.unit.suffixes), "FOO")
        mid = (param.low + param.high) / 2
        options += [f"{mid:g} {foreign}", f"{mid:g}FOO"]
    text = draw(st.sampled_from(options))
    header = draw(header_spelling(spec.header))
    return ScpiText(f"{header} {text}", error=int(ErrorCode.DATA_TYPE_ERROR))


@st.composite
def _wrong_form(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    """A form the command does not have, or a parameter count it does not take."""
    choices: list[tuple[str, bool, ErrorCode]] = []
    if not spec.can_query:
        choices.append(("", True, ErrorCode.COMMAND_ERROR))
    if not spec.can_set:
        choices.append(("", False, ErrorCode.COMMAND_ERROR))
    if spec.can_set and spec.param is not None:
        choices.append(("", False, ErrorCode.MISSING_PARAMETER))
        choices.append((" 1,2", False, ErrorCode.PARAMETER_NOT_ALLOWED))
    if spec.can_set and spec.param is None:
        choices.append((" 1", False, ErrorCode.PARAMETER_NOT_ALLOWED))
    if spec.can_query and spec.query_param is None:
        choices.append((" STAT", True, ErrorCode.PARAMETER_NOT_ALLOWED))
    if spec.can_query and spec.query_param is not None:
        choices.append((" MAX,MIN", True, ErrorCode.PARAMETER_NOT_ALLOWED))
    params, query, code = draw(st.sampled_from(choices))
    header = draw(header_spelling(spec.header, query=query))
    return ScpiText(header + params, error=int(code))


@st.composite
def _syntax_error(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    header = draw(header_spelling(spec.header, absolute=True))
    # (An unclosed quote is left out: it would swallow the ';' of the units after it.)
    tail = draw(st.sampled_from(("::X", " 1,,2", " 47.5.3", ",1", " +-1", " 1.2.3e4",
                                 " #Hxyz", " 1,")))
    if spec.header.common and tail == "::X":
        tail = " 1,,2"
    return ScpiText(header + tail, error=int(ErrorCode.SYNTAX_ERROR))


@st.composite
def _invalid_character(draw: st.DrawFn, spec: CommandSpec) -> ScpiText:
    header = draw(header_spelling(spec.header, absolute=True))
    bad = draw(st.sampled_from(FORBIDDEN_CHARACTERS))
    where = draw(st.sampled_from(("after", "param")))
    text = f"{header}{bad}" if where == "after" else f"{header} 1{bad}"
    return ScpiText(text, error=int(ErrorCode.INVALID_CHARACTER))


def invalid_commands(specs: Sequence[CommandSpec] = COMMAND_TABLE) -> st.SearchStrategy[ScpiText]:
    """Program message units that must push one error and change nothing.

    Covers -100 (a form the command lacks), -101 (a character the grammar forbids),
    -102 (malformed syntax), -104 (wrong data type or suffix), -108, -109, -113 (an
    undefined header, also one between the short and the long form), -222 (out of
    range after the unit, or beyond any float), -223 (a keyword over 12 characters)
    and -224 (an unknown keyword, ``MIN``/``DEF`` where undefined).

    Returns
    -------
    SearchStrategy of ScpiText
        With ``error`` set to the code the unit pushes.
    """
    specs = tuple(specs)
    by_id = {spec.id: spec for spec in specs}

    def of(ids: list[CommandId], build) -> st.SearchStrategy[ScpiText]:
        # Drawn by id so the strategy's repr stays short.
        return st.sampled_from(ids).flatmap(lambda cid: build(by_id[cid]))

    every = [s.id for s in specs]
    with_param = [s.id for s in specs if s.param is not None]
    numeric = [s.id for s in specs if isinstance(s.param, NumericParam)]
    options = [
        _unknown_header(specs),
        of(every, _wrong_form),
        of(every, _syntax_error),
        of(every, _invalid_character),
    ]
    if with_param:
        options.append(of(with_param, _bad_keyword))
        options.append(of(with_param, _wrong_type))
    if numeric:
        options.append(of(numeric, _out_of_range))
    return st.one_of(options)


# ------------------------------------------------------------ raw streams
#: bytes that steer the framer and lexer (terminators, separators, quotes, bad bytes)
_INTERESTING = (b"\n", b"\r", b"\r\n", b";", b":", b"?", b"*", b",", b" ", b"\t", b"'", b'"',
                b"#", b"#H", b"\x00", b"\x7f", b"\xff", b"\x80")


def garbage_bytes(*, max_size: int = 300, allow_newline: bool = True,
                  ) -> st.SearchStrategy[bytes]:
    """Arbitrary bytes, biased toward the ones the framer and lexer act on.

    Parameters
    ----------
    max_size : int
        Longest result, bytes (roughly: pieces are joined).
    allow_newline : bool
        Whether a line end (LF or CR) may occur (False: the garbage stays within one
        line).
    """
    pieces = st.one_of(st.binary(max_size=16), st.sampled_from(_INTERESTING),
                       st.sampled_from([b"FREQ", b"MEAS:", b"SYST:ERR?", b"47.5kHz", b"MAX",
                                        b"*IDN?", b"X" * 64]))
    data = st.lists(pieces, max_size=max(1, max_size // 8)).map(b"".join).map(
        lambda b: b[:max_size])
    if not allow_newline:
        data = data.map(lambda b: b.replace(b"\n", b"").replace(b"\r", b""))
    return data


def garbage_line(*, max_size: int = 300) -> st.SearchStrategy[bytes]:
    """Garbage ended by LF: one line (possibly over-long or with bad bytes) to resync after."""
    return garbage_bytes(max_size=max_size, allow_newline=False).map(lambda b: b + b"\n")


@st.composite
def chunked(draw: st.DrawFn, data: bytes, *, max_pieces: int = 16) -> list[bytes]:
    """``data`` cut into pieces at drawn positions (empty pieces included), in order.

    ``b"".join(result) == data`` always holds.
    """
    cuts = draw(st.lists(st.integers(0, len(data)), max_size=max_pieces))
    edges = [0, *sorted(cuts), len(data)]
    return [data[a:b] for a, b in itertools.pairwise(edges)]

