"""The control port's command set: inject, clear and list faults in SCPI style.

A line is framed as on the host port (LF, at most 256 bytes, printable ASCII) and
holds commands separated by ``;``; each command stands alone (resolved from the root).
Mnemonics take the short or the long form in any letter case. The fault names are
header-like paths (``SENSor:NACK``), given as the first parameter::

    *IDN?                          identity
    *OPC?                          1, once every earlier command is done (a host that
                                   writes to both ports syncs on it)
    *CLS                           clear this port's error queue
    SYSTem:ERRor[:NEXT]?           pop this port's oldest error
    SYSTem:TIME?                   simulated time, s
    FAULT:INJect <name>[,<arg>...] inject (or replace) a fault
    FAULT:CLEar <name>[,<target>]  clear that fault (every target if none is named)
    FAULT:CLEar ALL                clear every fault
    FAULT:LIST?                    the active faults, "NAME,arg,..." each, or NONE
    FAULT:COUNt?                   how many faults are active

Numbers are the host port's: lexed by :func:`~usmdrive.protocol.lexer.lex_parameter`
and converted and range-checked by a :class:`~usmdrive.protocol.arguments.NumericParam`
per fault (:data:`NUMBERS`), so the syntax, the suffixes, the saturation of any
exponent and the error codes are those of PROTOCOL.md section 4.4.

Errors go onto this port's own queue (16 entries) with the standard SCPI codes; the
host port never sees any of it. A command that fails changes nothing.
"""

from __future__ import annotations

import enum
import re
from collections.abc import Callable
from dataclasses import dataclass
from decimal import Decimal
from types import MappingProxyType
from typing import TYPE_CHECKING

from usmdrive import __version__
from usmdrive.faults.kinds import (
    FAULT_CLASSES,
    MAX_DELAY_S,
    MAX_JUMP_HZ,
    MAX_SAG_V,
    Fault,
    FaultConflictError,
    FaultKind,
    FaultRangeError,
    Group,
)
from usmdrive.protocol import Vibrator
from usmdrive.protocol.arguments import NumericParam
from usmdrive.protocol.errors import ErrorCode, ErrorQueue, ScpiError
from usmdrive.protocol.formatting import format_error, format_reply, format_response_message
from usmdrive.protocol.framer import Frame, FrameKind, decode
from usmdrive.protocol.lexer import lex_parameter
from usmdrive.protocol.mnemonics import HeaderPattern
from usmdrive.protocol.units import HERTZ, SECOND, Unit

if TYPE_CHECKING:
    from usmdrive.faults.injector import FaultInjector

IDENTITY = f"usmdrive,USM-DV fault injector,0001,{__version__}"

_HEADER = re.compile(r"\s*(:?[A-Za-z*][A-Za-z0-9_:]*)(\?)?(?:\s+(.*?))?\s*$", re.DOTALL)
_KEYWORD = re.compile(r"[A-Za-z][A-Za-z0-9_:]*")


class Op(enum.Enum):
    """The control port's commands."""

    IDN = "*IDN"
    OPC = "*OPC"
    CLS = "*CLS"
    ERR = "SYST:ERR"
    TIME = "SYST:TIME"
    INJ = "FAULT:INJ"
    CLE = "FAULT:CLE"
    LIST = "FAULT:LIST"
    COUN = "FAULT:COUN"


@dataclass(frozen=True)
class _Spec:
    header: HeaderPattern
    op: Op
    query: bool  #: True: query only; False: set only


SPECS = tuple(
    _Spec(HeaderPattern.parse(text), op, query)
    for text, op, query in (
        ("*IDN", Op.IDN, True),
        ("*OPC", Op.OPC, True),
        ("*CLS", Op.CLS, False),
        ("SYSTem:ERRor[:NEXT]", Op.ERR, True),
        ("SYSTem:TIME", Op.TIME, True),
        ("FAULT:INJect", Op.INJ, False),
        ("FAULT:CLEar", Op.CLE, False),
        ("FAULT:LIST", Op.LIST, True),
        ("FAULT:COUNt", Op.COUN, True),
    )
)

#: how each fault is spelled on the control port
FAULT_NAMES: dict[FaultKind, HeaderPattern] = {
    kind: HeaderPattern.parse(text)
    for kind, text in (
        (FaultKind.SENSOR_NACK, "SENSor:NACK"),
        (FaultKind.SENSOR_FROZEN, "SENSor:FROZen"),
        (FaultKind.I2C_STUCK, "I2C:STUCK"),
        (FaultKind.BRIDGE_SHORT, "BRIDge:SHORt"),
        (FaultKind.GROUP_OPEN, "PIEZo:OPEN"),
        (FaultKind.SUPPLY_SAG, "SUPPly:SAG"),
        (FaultKind.ROTOR_JAM, "ROTor:JAM"),
        (FaultKind.RESONANCE_JUMP, "RESonance:JUMP"),
        (FaultKind.LINE_DROP, "LINE:DROP"),
        (FaultKind.LINE_FLIP, "LINE:FLIP"),
        (FaultKind.LINE_DELAY, "LINE:DELay"),
    )
}

#: the bus voltage a sag goes to: a DC voltage, not the host's peak to peak
BUS_VOLT = Unit("V", MappingProxyType({"V": Decimal(1), "MV": Decimal("1e-3")}))

#: each number a fault takes, parsed and range-checked as the host port's numbers are
NUMBERS: dict[FaultKind, NumericParam] = {
    FaultKind.SUPPLY_SAG: NumericParam(BUS_VOLT, 0.0, MAX_SAG_V),
    FaultKind.RESONANCE_JUMP: NumericParam(HERTZ, -MAX_JUMP_HZ, MAX_JUMP_HZ),
    FaultKind.LINE_DROP: NumericParam(None, 0.0, 1.0),
    FaultKind.LINE_FLIP: NumericParam(None, 0.0, 1.0),
    FaultKind.LINE_DELAY: NumericParam(SECOND, 0.0, MAX_DELAY_S, low_open=True),
}

_VIBRATORS = {
    "STAT": Vibrator.STAT,
    "STATOR": Vibrator.STAT,
    "ROT": Vibrator.ROT,
    "ROTOR": Vibrator.ROT,
}
_GROUPS = {g.value: g for g in Group}


def _error(code: ErrorCode, detail: str) -> ScpiError:
    return ScpiError(int(code), detail=detail)


def _vibrator(token: str, *, both: bool = False) -> Vibrator | None:
    word = _keyword(token)
    if both and word == "BOTH":
        return None
    if word not in _VIBRATORS:
        raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"not a vibrator: {token!r}")
    return _VIBRATORS[word]


def _group(token: str) -> Group:
    word = _keyword(token)
    if word not in _GROUPS:
        raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"not a piezo group: {token!r}")
    return _GROUPS[word]


def _keyword(token: str) -> str:
    if not _KEYWORD.fullmatch(token):
        raise _error(ErrorCode.DATA_TYPE_ERROR, f"expected a keyword, got {token!r}")
    return token.upper()


def _number(kind: FaultKind) -> Callable[[str], float]:
    param = NUMBERS[kind]

    def convert(token: str) -> float:
        return float(param.convert(lex_parameter(token)))

    return convert


#: the arguments of each fault: (converter, required), in order
ARGUMENTS: dict[FaultKind, tuple[tuple[Callable[[str], object], bool], ...]] = {
    FaultKind.SENSOR_NACK: ((_vibrator, True),),
    FaultKind.SENSOR_FROZEN: ((_vibrator, True),),
    FaultKind.I2C_STUCK: (),
    FaultKind.BRIDGE_SHORT: ((_group, True),),
    FaultKind.GROUP_OPEN: ((_group, True),),
    FaultKind.SUPPLY_SAG: ((_number(FaultKind.SUPPLY_SAG), True),),
    FaultKind.ROTOR_JAM: (),
    FaultKind.RESONANCE_JUMP: (
        (_number(FaultKind.RESONANCE_JUMP), True),
        (lambda t: _vibrator(t, both=True), False),
    ),
    FaultKind.LINE_DROP: ((_number(FaultKind.LINE_DROP), True),),
    FaultKind.LINE_FLIP: ((_number(FaultKind.LINE_FLIP), True),),
    FaultKind.LINE_DELAY: ((_number(FaultKind.LINE_DELAY), True),),
}


def fault_kind(token: str) -> FaultKind:
    """The fault a name (``SENS:NACK``, ``sensor:nack``, ...) stands for."""
    if not _KEYWORD.fullmatch(token):
        raise _error(ErrorCode.DATA_TYPE_ERROR, f"expected a fault name, got {token!r}")
    words = tuple(token.lstrip(":").upper().split(":"))
    for kind, pattern in FAULT_NAMES.items():
        if pattern.matches(words):
            return kind
    raise _error(ErrorCode.ILLEGAL_PARAMETER_VALUE, f"no fault {token!r}")


def parse_fault(tokens: list[str]) -> Fault:
    """The fault ``FAULT:INJ`` names: its name then its arguments."""
    kind = fault_kind(tokens[0])
    specs = ARGUMENTS[kind]
    args = tokens[1:]
    if len(args) > len(specs):
        raise _error(
            ErrorCode.PARAMETER_NOT_ALLOWED, f"{kind.value} takes {len(specs)} argument(s)"
        )
    if len(args) < sum(required for _, required in specs):
        raise _error(ErrorCode.MISSING_PARAMETER, f"{kind.value} needs its argument")
    values = [convert(token) for (convert, _), token in zip(specs, args, strict=False)]
    try:
        return FAULT_CLASSES[kind](*values)
    except FaultRangeError as exc:
        raise _error(ErrorCode.DATA_OUT_OF_RANGE, str(exc)) from exc


class ControlInterpreter:
    """The control port's handler: bytes in, reply bytes out, faults into the injector.

    Parameters
    ----------
    faults : FaultInjector
        The engine's fault registry.
    clock : callable
        Simulated time now, s.
    on_change : callable, optional
        Told of every fault change, as text (``"inject SUPP:SAG,9.0"``), for a log.
    """

    def __init__(
        self,
        faults: FaultInjector,
        clock: Callable[[], float],
        *,
        on_change: Callable[[str], None] | None = None,
    ) -> None:
        self._faults = faults
        self._clock = clock
        self._on_change = on_change
        self._queue = ErrorQueue(16)
        self._pending = bytearray()

    @property
    def error_queue(self) -> ErrorQueue:
        """This port's error queue."""
        return self._queue

    def feed(self, data: bytes) -> bytes:
        """Process received bytes; return the replies of every line completed in them."""
        self._pending += data
        replies: list[bytes] = []
        while True:
            used, frame = decode(self._pending)
            if used == 0:
                break
            del self._pending[:used]
            if frame is not None:
                replies.extend(self._run_line(frame))
        return b"".join(replies)

    def _run_line(self, frame: Frame) -> list[bytes]:
        if frame.kind is FrameKind.OVERRUN:
            self._queue.push(int(ErrorCode.INPUT_BUFFER_OVERRUN))
            return []
        if frame.kind is FrameKind.INVALID:
            self._queue.push(int(ErrorCode.INVALID_CHARACTER))
            return []
        replies: list[str] = []
        units = frame.text.split(";")
        if units and not units[-1].strip():
            units.pop()  # a trailing ";" (or an empty line) ends nothing
        for unit in units:
            try:
                reply = self._run_unit(unit)
            except ScpiError as exc:
                self._queue.push(exc.code, exc.text)
                continue
            if reply is not None:
                replies.append(reply)
        # One response message per line, as on the host port (IEEE 488.2 8.4).
        message = format_response_message(replies)
        return [message] if message else []

    def _run_unit(self, unit: str) -> str | None:
        m = _HEADER.fullmatch(unit)
        if m is None:
            raise _error(ErrorCode.SYNTAX_ERROR, f"bad command {unit.strip()!r}")
        typed, query, rest = m.group(1), m.group(2) is not None, m.group(3)
        tokens = [t.strip() for t in rest.split(",")] if rest else []
        if any(not t for t in tokens):
            raise _error(ErrorCode.SYNTAX_ERROR, "empty parameter")
        common = typed.startswith("*")
        words = (typed[1:].upper(),) if common else tuple(typed.lstrip(":").upper().split(":"))
        spec = next(
            (s for s in SPECS if s.header.common == common and s.header.matches(words)), None
        )
        if spec is None:
            raise _error(ErrorCode.UNDEFINED_HEADER, f"no command {typed!r}")
        if query != spec.query:
            raise _error(
                ErrorCode.COMMAND_ERROR,
                f"{spec.header.text} " + ("has no query form" if query else "is a query only"),
            )
        return self._execute(spec.op, tokens)

    def _execute(self, op: Op, tokens: list[str]) -> str | None:
        if op in (Op.IDN, Op.OPC, Op.CLS, Op.ERR, Op.TIME, Op.LIST, Op.COUN) and tokens:
            raise _error(ErrorCode.PARAMETER_NOT_ALLOWED, f"{op.value} takes no parameter")
        if op is Op.IDN:
            return IDENTITY
        if op is Op.OPC:
            return "1"
        if op is Op.CLS:
            self._queue.clear()
            return None
        if op is Op.ERR:
            return format_error(*self._queue.pop())
        if op is Op.TIME:
            return format_reply(self._clock())
        if op is Op.LIST:
            active = self._faults.active()
            return ",".join(f'"{f.describe()}"' for f in active) if active else "NONE"
        if op is Op.COUN:
            return str(len(self._faults.active()))
        if not tokens:
            raise _error(ErrorCode.MISSING_PARAMETER, f"{op.value} needs a fault name")
        if op is Op.INJ:
            fault = parse_fault(tokens)
            try:
                self._faults.inject(fault)
            except FaultConflictError as exc:
                raise _error(ErrorCode.SETTINGS_CONFLICT, str(exc)) from exc
            self._changed(f"inject {fault.describe()}")
            return None
        self._clear(tokens)
        return None

    def _clear(self, tokens: list[str]) -> None:
        if tokens[0].upper() == "ALL":
            if len(tokens) > 1:
                raise _error(ErrorCode.PARAMETER_NOT_ALLOWED, "FAULT:CLE ALL takes nothing more")
            self._faults.clear_all()
            self._changed("clear all")
            return
        kind = fault_kind(tokens[0])
        if len(tokens) > 2:
            raise _error(ErrorCode.PARAMETER_NOT_ALLOWED, "FAULT:CLE takes a name and a target")
        target = None
        if len(tokens) == 2:
            if FAULT_CLASSES[kind].target_field is None:
                raise _error(ErrorCode.PARAMETER_NOT_ALLOWED, f"{kind.value} has no target")
            # BOTH (a jump of both resonances, as injected) clears every jump
            target = (
                _group(tokens[1])
                if kind in (FaultKind.BRIDGE_SHORT, FaultKind.GROUP_OPEN)
                else _vibrator(tokens[1], both=kind is FaultKind.RESONANCE_JUMP)
            )
        self._faults.clear(kind, target)
        self._changed(f"clear {kind.value}" + (f",{target.value}" if target else ""))

    def _changed(self, text: str) -> None:
        if self._on_change is not None:
            self._on_change(text)
