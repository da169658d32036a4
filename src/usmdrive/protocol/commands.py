"""The command table: every command of the protocol, as data.

One :class:`CommandSpec` per command names its header pattern, which forms exist
(set, query), the parameter of the set form with its range and unit, and the optional
argument of the query form. The parser turns text into immutable :class:`Command`
values; nothing else in the protocol layer knows a command by name.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from types import MappingProxyType

from usmdrive.modes import Direction, Mode
from usmdrive.protocol.arguments import (
    LIMIT_QUERY,
    BooleanParam,
    ChoiceParam,
    NumericParam,
    ParamSpec,
)
from usmdrive.protocol.mnemonics import HeaderPattern
from usmdrive.protocol.units import DEGREE, HERTZ, NEWTON_METRE, SECOND, VOLT_PP


class Vibrator(enum.Enum):
    """Which vibrator a measurement concerns (the optional ``STAT|ROT`` argument)."""

    STAT = "STAT"  #: the stator
    ROT = "ROT"  #: the rotor (itself a vibrator in this motor)


class CommandId(enum.Enum):
    """Every command of the protocol; the value is its shortest spelling."""

    IDN = "*IDN"
    RST = "*RST"
    CLS = "*CLS"
    OPC = "*OPC"
    WAI = "*WAI"
    ESR = "*ESR"
    STB = "*STB"
    ESE = "*ESE"
    SRE = "*SRE"
    SYST_ERR = "SYST:ERR"
    SYST_ERR_COUN = "SYST:ERR:COUN"
    SYST_ERR_ALL = "SYST:ERR:ALL"
    SYST_VERS = "SYST:VERS"
    SYST_TIME = "SYST:TIME"
    SYST_STEP = "SYST:STEP"
    SYST_POW = "SYST:POW"
    SYST_OVER = "SYST:OVER"
    SYST_CLOC = "SYST:CLOC"
    SYST_ECHO = "SYST:ECHO"
    TST = "*TST"
    STAT_OPER = "STAT:OPER"
    STAT_OPER_COND = "STAT:OPER:COND"
    STAT_OPER_ENAB = "STAT:OPER:ENAB"
    STAT_QUES = "STAT:QUES"
    STAT_QUES_COND = "STAT:QUES:COND"
    STAT_QUES_ENAB = "STAT:QUES:ENAB"
    STAT_PRES = "STAT:PRES"
    FREQ = "FREQ"
    PHAS = "PHAS"
    VOLT = "VOLT"
    MODE = "MODE"
    DIR = "DIR"
    OUTP = "OUTP"
    OUTP_RAMP = "OUTP:RAMP"
    LOAD_TORQ = "LOAD:TORQ"
    MEAS_SPE = "MEAS:SPE"
    MEAS_SPE_RIPP = "MEAS:SPE:RIPP"
    MEAS_TORQ = "MEAS:TORQ"
    MEAS_POW = "MEAS:POW"
    MEAS_CURR = "MEAS:CURR"
    MEAS_FREQ = "MEAS:FREQ"
    MEAS_PHAS = "MEAS:PHAS"
    MEAS_TEMP = "MEAS:TEMP"
    MEAS_VOLT = "MEAS:VOLT"
    MEAS_CURR_AC = "MEAS:CURR:AC"


@dataclass(frozen=True)
class Command:
    """One parsed command, ready to execute.

    Attributes
    ----------
    id : CommandId
        Which command.
    query : bool
        The query form (``FREQ?``) rather than the set form (``FREQ 47500``).
    args : tuple
        Typed, range-checked arguments: a float in the base unit (Hz, deg, Vpp, s,
        N*m), an int (``*ESE``), a bool, or an Enum member (:class:`usmdrive.modes.Mode`,
        :class:`usmdrive.modes.Direction`, :class:`Vibrator`,
        :class:`usmdrive.protocol.arguments.Limit`). Empty when the command takes none
        or an optional argument was omitted.
    """

    id: CommandId
    query: bool
    args: tuple[object, ...] = ()


@dataclass(frozen=True)
class CommandSpec:
    """One row of the command table.

    Attributes
    ----------
    id : CommandId
        The command.
    header : HeaderPattern
        Its header (``[SOURce:]FREQuency``).
    can_set, can_query : bool
        Which forms exist.
    param : ParamSpec or None
        The set form's one parameter (None: the set form takes none).
    query_param : ParamSpec or None
        The query form's one optional argument (None: the query takes none).
    summary : str
        What it does, one line, for PROTOCOL.md and ``help``.
    """

    id: CommandId
    header: HeaderPattern
    can_set: bool
    can_query: bool
    param: ParamSpec | None
    query_param: ParamSpec | None
    summary: str


def _spec(
    command_id: CommandId,
    header: str,
    summary: str,
    *,
    set_form: bool = False,
    query_form: bool = False,
    param: ParamSpec | None = None,
    query_param: ParamSpec | None = None,
) -> CommandSpec:
    return CommandSpec(
        id=command_id,
        header=HeaderPattern.parse(header),
        can_set=set_form or param is not None,
        can_query=query_form,
        param=param,
        query_param=query_param,
        summary=summary,
    )


def _status_register(ids: tuple[CommandId, CommandId, CommandId], root: str,
                     name: str) -> tuple[CommandSpec, ...]:
    """The event, condition and enable commands of one SCPI-99 status register."""
    event, condition, enable = ids
    return (
        _spec(event, f"{root}[:EVENt]", f"read and clear the {name} event register",
              query_form=True),
        _spec(condition, f"{root}:CONDition", f"{name} condition register", query_form=True),
        _spec(enable, f"{root}:ENABle", f"{name} event enable mask", param=_ENABLE,
              query_form=True),
    )


_BOOL = BooleanParam()
_VIBRATOR = ChoiceParam.of(Vibrator, STAT="STATor", ROT="ROTor")
_MODE = ChoiceParam.of(Mode, STAT="STATor", ROT="ROTor", DUAL="DUAL", DIFF="DIFFerential")
_DIRECTION = ChoiceParam.of(Direction, FWD="FWD", REV="REV")
_MASK = NumericParam(None, 0, 255, default=0, integer=True)
#: SCPI-99 status enable registers are 16 bits wide, bit 15 always 0
_ENABLE = NumericParam(None, 0, 32767, default=0, integer=True)
#: the marker a host echoes to find its place in the reply stream
_MARKER = NumericParam(None, 0, 2147483647, integer=True)

#: the protocol, one entry per command
COMMAND_TABLE: tuple[CommandSpec, ...] = (
    _spec(CommandId.IDN, "*IDN", "identity", query_form=True),
    _spec(CommandId.RST, "*RST", "reset every setting to its default", set_form=True),
    _spec(CommandId.CLS, "*CLS", "clear the error queue and the event register", set_form=True),
    _spec(CommandId.OPC, "*OPC", "operation complete", set_form=True, query_form=True),
    _spec(CommandId.WAI, "*WAI", "wait for earlier commands (they are done)", set_form=True),
    _spec(CommandId.ESR, "*ESR", "read and clear the event status register", query_form=True),
    _spec(CommandId.STB, "*STB", "read the status byte", query_form=True),
    _spec(CommandId.ESE, "*ESE", "event status enable mask", param=_MASK, query_form=True),
    _spec(CommandId.SRE, "*SRE", "service request enable mask", param=_MASK, query_form=True),
    _spec(CommandId.SYST_ERR, "SYSTem:ERRor[:NEXT]", "pop the oldest error", query_form=True),
    _spec(CommandId.SYST_ERR_COUN, "SYSTem:ERRor:COUNt", "errors queued", query_form=True),
    _spec(CommandId.SYST_ERR_ALL, "SYSTem:ERRor:ALL", "pop every error", query_form=True),
    _spec(CommandId.SYST_VERS, "SYSTem:VERSion", "SCPI version", query_form=True),
    _spec(CommandId.SYST_TIME, "SYSTem:TIME", "simulated time since start or *RST",
          query_form=True),
    _spec(CommandId.SYST_STEP, "SYSTem:STEP", "advance virtual time",
          param=NumericParam(SECOND, 0.0, 60.0, low_open=True)),
    _spec(CommandId.SYST_POW, "SYSTem:POWer", "bridge supply hard switch (12 V)",
          param=_BOOL, query_form=True),
    _spec(CommandId.SYST_OVER, "SYSTem:OVERrun", "engine steps that missed their deadline",
          query_form=True),
    _spec(CommandId.SYST_CLOC, "SYSTem:CLOCk", "how simulated time advances: REAL or VIRT",
          query_form=True),
    _spec(CommandId.SYST_ECHO, "SYSTem:ECHO", "reply the marker given (resynchronisation)",
          query_form=True, query_param=_MARKER),
    _spec(CommandId.TST, "*TST", "firmware self-test: 0 passed, else the failure bits",
          query_form=True),
    *_status_register((CommandId.STAT_OPER, CommandId.STAT_OPER_COND, CommandId.STAT_OPER_ENAB),
                      "STATus:OPERation", "operation"),
    *_status_register((CommandId.STAT_QUES, CommandId.STAT_QUES_COND, CommandId.STAT_QUES_ENAB),
                      "STATus:QUEStionable", "questionable"),
    _spec(CommandId.STAT_PRES, "STATus:PRESet",
          "operation and questionable enable masks to 0", set_form=True),
    _spec(CommandId.FREQ, "[SOURce:]FREQuency", "drive frequency",
          param=NumericParam(HERTZ, 40000.0, 60000.0, default=47500.0),
          query_form=True, query_param=LIMIT_QUERY),
    _spec(CommandId.PHAS, "[SOURce:]PHASe", "phase of rotor signals A', B' against A, B",
          param=NumericParam(DEGREE, -180.0, 180.0, default=0.0),
          query_form=True, query_param=LIMIT_QUERY),
    _spec(CommandId.VOLT, "[SOURce:]VOLTage", "target drive amplitude, peak to peak",
          param=NumericParam(VOLT_PP, 0.0, 350.0, default=300.0),
          query_form=True, query_param=LIMIT_QUERY),
    _spec(CommandId.MODE, "MODE", "operating mode", param=_MODE, query_form=True),
    _spec(CommandId.DIR, "DIRection", "direction of rotation", param=_DIRECTION,
          query_form=True),
    _spec(CommandId.OUTP, "OUTPut[:STATe]", "soft start / soft stop", param=_BOOL,
          query_form=True),
    _spec(CommandId.OUTP_RAMP, "OUTPut:RAMP", "soft start/stop ramp time",
          param=NumericParam(SECOND, 0.0, 10.0, default=0.1),
          query_form=True, query_param=LIMIT_QUERY),
    _spec(CommandId.LOAD_TORQ, "LOAD:TORQue", "braking torque of the dynamometer",
          param=NumericParam(NEWTON_METRE, 0.0, 2.0, default=0.0),
          query_form=True, query_param=LIMIT_QUERY),
    _spec(CommandId.MEAS_SPE, "MEASure:SPEed", "rotor speed, rpm, signed", query_form=True),
    _spec(CommandId.MEAS_SPE_RIPP, "MEASure:SPEed:RIPPle",
          "peak-to-peak speed over mean speed over the last second, %", query_form=True),
    _spec(CommandId.MEAS_TORQ, "MEASure:TORQue", "shaft torque, N*m", query_form=True),
    _spec(CommandId.MEAS_POW, "MEASure:POWer", "mechanical output power, W", query_form=True),
    _spec(CommandId.MEAS_CURR, "MEASure:CURRent", "bridge current from the I2C sensor, A",
          query_form=True, query_param=_VIBRATOR),
    _spec(CommandId.MEAS_FREQ, "MEASure:FREQuency", "frequency actually produced, Hz",
          query_form=True),
    _spec(CommandId.MEAS_PHAS, "MEASure:PHASe", "phase of bridge current against voltage, deg",
          query_form=True, query_param=_VIBRATOR),
    _spec(CommandId.MEAS_TEMP, "MEASure:TEMPerature", "vibrator temperature, degC",
          query_form=True, query_param=_VIBRATOR),
    _spec(CommandId.MEAS_VOLT, "MEASure:VOLTage", "piezo voltage of group A or A', Vpp",
          query_form=True, query_param=_VIBRATOR),
    _spec(CommandId.MEAS_CURR_AC, "MEASure:CURRent:AC",
          "current amplitude into group A or A', A peak", query_form=True,
          query_param=_VIBRATOR),
)

#: the table by command
SPECS: MappingProxyType[CommandId, CommandSpec] = MappingProxyType(
    {spec.id: spec for spec in COMMAND_TABLE}
)


def find_spec(words: tuple[str, ...], *, common: bool) -> CommandSpec | None:
    """The command whose header the upper-case mnemonics ``words`` spell, if any.

    Parameters
    ----------
    words : tuple of str
        Absolute header path, root first (for a common command, its name without ``*``).
    common : bool
        Whether the header was typed with ``*``.
    """
    for spec in COMMAND_TABLE:
        if spec.header.common == common and spec.header.matches(words):
            return spec
    return None
