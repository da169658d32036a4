"""A model of the drive as PROTOCOL.md describes it, to check a live drive's replies against.

It keeps the settings, simulated time, the error queue, the event register and its
masks, and the recent history of what the bridges drive (for the speed bound). Every
reply of a live drive is checked as it comes; the model then takes the command's
effect. Device-specific errors (positive codes) are raised by the firmware on its own
(a stalled rotor, say) and are accepted wherever they appear; the standard codes must
match exactly and in order.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections import deque
from dataclasses import dataclass

from tests.fuzz.bounds import DriveKey, NoLoadSpeeds
from usmdrive.modes import Direction, Mode
from usmdrive.power.pwm import period_counts_for, produced_frequency
from usmdrive.protocol import Command, CommandId, Limit
from usmdrive.protocol.arguments import NumericParam
from usmdrive.protocol.commands import SPECS
from usmdrive.protocol.errors import STANDARD_TEXT, ErrorCode
from usmdrive.protocol.status import (
    REGISTER_MASK,
    EventBit,
    OperationBit,
    QuestionableBit,
    StatusBit,
    event_bit_for,
)

#: device-specific codes the firmware may raise on its own (PROTOCOL.md section 8.3)
DEVICE_CODES = frozenset({101, 102, 104})
#: error queue capacity
QUEUE_SIZE = 16
#: how long a drive setting keeps bounding the speed after it was left, beyond the
#: ramp (the rotor spins down in milliseconds; this is generous), s
SPIN_DOWN_S = 1.0
#: after the drive stops, the piezo groups must read at most this much, Vpp: what the
#: network still rings with after the ramp-down (the stopped PWM holds both low sides
#: on; zero-width pulses that kept switching once gave 10 Vpp)
IDLE_VPP = 1.0
#: time after the ramp-down before the idle voltage is checked, s
IDLE_SETTLE_S = 0.02
#: SCPI numeric response data
NUMBER = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?")
_ERROR_ENTRY = re.compile(r'(-?\d+),"((?:[^"]|"")*)"')


@dataclass(frozen=True)
class Settings:
    """The host-visible settings (the ``*RST`` values by default)."""

    frequency_hz: float = 47500.0
    phase_deg: float = 0.0
    voltage_vpp: float = 300.0
    mode: Mode = Mode.STAT
    direction: Direction = Direction.FWD
    output: bool = False
    ramp_s: float = 0.1
    load_torque_nm: float = 0.0
    supply_on: bool = True


#: command -> the settings field it sets and reads
FIELDS = {
    CommandId.FREQ: "frequency_hz",
    CommandId.PHAS: "phase_deg",
    CommandId.VOLT: "voltage_vpp",
    CommandId.MODE: "mode",
    CommandId.DIR: "direction",
    CommandId.OUTP: "output",
    CommandId.OUTP_RAMP: "ramp_s",
    CommandId.LOAD_TORQ: "load_torque_nm",
    CommandId.SYST_POW: "supply_on",
}


def _number(reply: str) -> float:
    assert NUMBER.fullmatch(reply), f"not SCPI numeric response data: {reply!r}"
    value = float(reply)
    assert math.isfinite(value), reply
    return value


def parse_errors(reply: str) -> list[tuple[int, str]]:
    """The entries of a ``SYST:ERR?`` or ``SYST:ERR:ALL?`` reply."""
    entries = [
        (int(m.group(1)), m.group(2).replace('""', '"')) for m in _ERROR_ENTRY.finditer(reply)
    ]
    assert ",".join(f'{c},"{t.replace(chr(34), chr(34) * 2)}"' for c, t in entries) == reply, (
        f"malformed error reply {reply!r}"
    )
    return entries


class DriveModel:
    """What a host may expect of the drive.

    Parameters
    ----------
    speeds : NoLoadSpeeds
        The plant's no-load speeds (for the speed bound).
    clock_hz : float
        PWM clock (``FREQ?`` is ``clock_hz / N``).
    period_s : float
        Control period (``SYST:STEP`` advances whole periods).
    """

    def __init__(self, speeds: NoLoadSpeeds, clock_hz: float, period_s: float) -> None:
        self.speeds = speeds
        self.clock_hz = clock_hz
        self.period_s = period_s
        self.queue: deque[int] = deque()
        self.ese = 0
        self.sre = 0
        self.esr = 0
        #: SCPI-99 operation and questionable enable masks (events are the firmware's)
        self.operation_enable = 0
        self.questionable_enable = 0
        #: highest temperature read, degC (for the report)
        self.max_temp_c = -math.inf
        #: most negative and most positive speed read, rpm
        self.speed_range = (0.0, 0.0)
        self.reset()
        self.last_drain_s = 0.0

    # ------------------------------------------------------------ state
    def reset(self) -> None:
        """``*RST``: default settings, time 0, motor at rest (queue and masks kept)."""
        self.settings = Settings()
        self.time_s = 0.0
        self.history: list[tuple[DriveKey | None, float]] = []
        self.idle_since = 0.0

    def clear_status(self) -> None:
        """``*CLS``."""
        self.queue.clear()
        self.esr = 0

    def produced(self, frequency_hz: float) -> float:
        """The frequency the PWM makes of a setting, Hz."""
        return produced_frequency(period_counts_for(frequency_hz, self.clock_hz), self.clock_hz)

    def drive_key(self) -> DriveKey | None:
        """What the bridges drive once the ramp is done (None: nothing)."""
        s = self.settings
        if not (s.output and s.supply_on) or s.voltage_vpp <= 0.0:
            return None
        return DriveKey(
            s.mode, s.direction, self.produced(s.frequency_hz), s.voltage_vpp, s.phase_deg
        )

    def _change(self, **changes: object) -> None:
        before = self.drive_key()
        self.settings = dataclasses.replace(self.settings, **changes)  # type: ignore[arg-type]
        after = self.drive_key()
        if "ramp_s" in changes:
            # A ramp under way now runs at the new rate.
            horizon = self.time_s + self.settings.ramp_s + SPIN_DOWN_S
            self.history = [(k, max(t, horizon)) for k, t in self.history]
        if after != before:
            horizon = self.time_s + self.settings.ramp_s + SPIN_DOWN_S
            self.history.append((before, horizon))
            if after is not None:
                # A mode or direction change ramps the old drive down first, and a
                # frequency, voltage or phase set meanwhile applies to it as well: the
                # old mode and direction then run at the new setting for a while.
                pending = {
                    (k.mode, k.direction)
                    for k, t in self.history
                    if k is not None and t >= self.time_s
                }
                pending.discard((after.mode, after.direction))
                for mode, direction in pending:
                    old = dataclasses.replace(after, mode=mode, direction=direction)
                    self.history.append((old, horizon))
            if after is None:
                self.idle_since = self.time_s

    def push(self, code: int) -> None:
        """An error the protocol must queue (with the overflow rule) and its ESR bit."""
        if len(self.queue) < QUEUE_SIZE:
            self.queue.append(code)
        else:
            self.queue[-1] = int(ErrorCode.QUEUE_OVERFLOW)
        bit = event_bit_for(code)
        if bit is not None:
            self.esr |= int(bit)

    def step(self, seconds: float) -> None:
        """``SYST:STEP``: whole control periods, at least one."""
        self.time_s += max(1, round(seconds / self.period_s)) * self.period_s

    def relevant_keys(self) -> list[DriveKey | None]:
        """The drive now and every drive left so recently that the rotor may still show it."""
        self.history = [(k, t) for k, t in self.history if t >= self.time_s]
        return [self.drive_key(), *(k for k, _ in self.history)]

    # ----------------------------------------------------- the commands
    def apply(self, command: Command) -> None:
        """The effect of a set command."""
        cid, args = command.id, command.args
        if cid is CommandId.RST:
            self.reset()
        elif cid is CommandId.CLS:
            self.clear_status()
        elif cid is CommandId.OPC:
            self.esr |= int(EventBit.OPC)
        elif cid is CommandId.ESE:
            self.ese = int(args[0])  # type: ignore[call-overload]
        elif cid is CommandId.SRE:
            self.sre = int(args[0]) & ~int(StatusBit.MSS)  # type: ignore[call-overload]
        elif cid is CommandId.SYST_STEP:
            self.step(float(args[0]))  # type: ignore[arg-type]
        elif cid is CommandId.STAT_OPER_ENAB:
            self.operation_enable = int(args[0])  # type: ignore[call-overload]
        elif cid is CommandId.STAT_QUES_ENAB:
            self.questionable_enable = int(args[0])  # type: ignore[call-overload]
        elif cid is CommandId.STAT_PRES:
            self.operation_enable = self.questionable_enable = 0
        elif cid in FIELDS:
            self._change(**{FIELDS[cid]: args[0]})
        else:
            assert cid is CommandId.WAI, f"no model of setting {cid}"

    def check_reply(self, command: Command, reply: str, *, replies_pending: bool) -> None:
        """Check a query's reply, then take its effect (popping errors, reading the ESR)."""
        cid, args = command.id, command.args
        if args and isinstance(args[0], Limit):
            param = SPECS[cid].param
            assert isinstance(param, NumericParam)
            assert _number(reply) == param.limit(args[0]), (command, reply)
        elif cid in FIELDS:
            self._check_setting(cid, reply)
        elif cid in _CHECKS:
            _CHECKS[cid](self, command, reply, replies_pending)
        else:
            raise AssertionError(f"no model of query {cid}")

    def _check_setting(self, cid: CommandId, reply: str) -> None:
        value = getattr(self.settings, FIELDS[cid])
        if cid is CommandId.FREQ:
            assert _number(reply) == self.produced(value), (reply, value)
        elif isinstance(value, bool):
            assert reply == ("1" if value else "0"), (cid, reply, value)
        elif isinstance(value, Mode | Direction):
            assert reply == value.value, (cid, reply, value)
        else:
            assert _number(reply) == value, (cid, reply, value)

    # -------------------------------------------------------- the queue
    def pop_error(self, reply: str) -> None:
        """``SYST:ERR?``: the oldest standard error, or a device error the firmware raised."""
        ((code, text),) = parse_errors(reply)
        if code in DEVICE_CODES:
            return
        expected = self.queue.popleft() if self.queue else 0
        assert code == expected, f"SYST:ERR? gave {code}, the model expects {expected}"
        assert text == STANDARD_TEXT[code], reply

    def pop_all(self, reply: str) -> None:
        """``SYST:ERR:ALL?``: every standard error in order, device errors anywhere."""
        entries = parse_errors(reply)
        codes = [c for c, _ in entries if c not in DEVICE_CODES]
        if codes == [0] and len(entries) == 1:
            codes = []
        assert codes == list(self.queue), f"queue {codes}, the model expects {list(self.queue)}"
        for code, text in entries:
            if code not in DEVICE_CODES and code != 0:
                assert text == STANDARD_TEXT[code], reply
        self.queue.clear()
        self.last_drain_s = self.time_s

    # ------------------------------------------------------- invariants
    def check_speed(self, reply: str) -> None:
        """The speed stays within the no-load range of every recent drive (a brake never drives)."""
        speed = _number(reply)
        low, high = self.speeds.allowed(self.relevant_keys())
        assert low <= speed <= high, (
            f"speed {speed} rpm outside [{low:.3f}, {high:.3f}] at {self.settings} "
            f"(t = {self.time_s:.3f} s, recent drives {self.relevant_keys()})"
        )
        self.speed_range = (min(self.speed_range[0], speed), max(self.speed_range[1], speed))

    def check_voltage(self, reply: str) -> None:
        """No drive voltage once the output (or the supply, or the amplitude) is off."""
        volts = _number(reply)
        assert volts >= 0.0, reply
        if (
            self.drive_key() is None
            and self.time_s - self.idle_since >= self.settings.ramp_s + IDLE_SETTLE_S
        ):
            assert volts <= IDLE_VPP, (
                f"{volts} Vpp at the piezo groups with the drive off since "
                f"{self.idle_since:.3f} s (t = {self.time_s:.3f} s, {self.settings})"
            )


def _identity(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    fields = reply.split(",")
    assert len(fields) == 4 and fields[0] == "usmdrive", reply


def _opc(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert reply == "1", reply


def _esr(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    value = int(reply)
    dde = int(EventBit.DDE)
    # DDE may also come from a device error the firmware raised on its own.
    assert value & ~dde == model.esr & ~dde, f"*ESR? {value}, the model expects {model.esr}"
    assert not model.esr & dde or value & dde, (value, model.esr)
    model.esr = 0


def _stb(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    value = int(reply)
    assert 0 <= value <= 255, reply
    assert bool(value & StatusBit.MAV) == pending, (value, pending)
    if model.queue:
        assert value & StatusBit.EAV, (value, list(model.queue))
    if model.esr & model.ese & ~int(EventBit.DDE):
        assert value & StatusBit.ESB, (value, model.esr, model.ese)
    if not model.ese & int(EventBit.DDE) and not model.esr & model.ese:
        assert not value & StatusBit.ESB, (value, model.esr, model.ese)
    assert bool(value & StatusBit.MSS) == bool(value & model.sre & ~int(StatusBit.MSS)), value
    # The summaries of the SCPI registers are only set by events their masks let through.
    if not model.operation_enable:
        assert not value & StatusBit.OPER, (value, model.operation_enable)
    if not model.questionable_enable:
        assert not value & StatusBit.QUES, (value, model.questionable_enable)


def _register_bits(defined: type[OperationBit] | type[QuestionableBit]):
    def check(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
        value = int(reply)
        assert 0 <= value <= REGISTER_MASK, reply
        assert not value & ~sum(int(b) for b in defined), (command.id, value)

    return check


def _echo(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert reply == str(int(command.args[0]) if command.args else 0), (command, reply)  # type: ignore[call-overload]


def _mask(name: str):
    def check(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
        assert int(reply) == getattr(model, name), (name, reply)

    return check


def _count(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert len(model.queue) <= int(reply) <= QUEUE_SIZE, (reply, list(model.queue))


def _time(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert math.isclose(_number(reply), model.time_s, rel_tol=1e-12, abs_tol=1e-9), (
        reply,
        model.time_s,
    )


def _temperature(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    temp = _number(reply)
    assert 0.0 < temp < 200.0, reply
    model.max_temp_c = max(model.max_temp_c, temp)


def _phase(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert -180.0 < _number(reply) <= 180.0, reply


def _finite(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    _number(reply)


def _ripple(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
    assert _number(reply) >= 0.0, reply  # peak to peak over |mean|, %


def _exact(text: str):
    def check(model: DriveModel, command: Command, reply: str, pending: bool) -> None:
        assert reply == text, (command.id, reply)

    return check


_CHECKS = {
    CommandId.IDN: _identity,
    CommandId.OPC: _opc,
    CommandId.ESR: _esr,
    CommandId.STB: _stb,
    CommandId.ESE: _mask("ese"),
    CommandId.SRE: _mask("sre"),
    CommandId.SYST_ERR: lambda m, c, r, p: m.pop_error(r),
    CommandId.SYST_ERR_COUN: _count,
    CommandId.SYST_ERR_ALL: lambda m, c, r, p: m.pop_all(r),
    CommandId.SYST_VERS: _exact("1999.0"),
    CommandId.SYST_TIME: _time,
    CommandId.SYST_OVER: _exact("0"),
    CommandId.SYST_CLOC: _exact("VIRT"),
    CommandId.SYST_ECHO: _echo,
    # no faults are injected: sensors answer, and the bus is 12 V behind a closed switch
    CommandId.TST: _exact("0"),
    CommandId.STAT_OPER: _register_bits(OperationBit),
    CommandId.STAT_OPER_COND: _register_bits(OperationBit),
    CommandId.STAT_OPER_ENAB: _mask("operation_enable"),
    CommandId.STAT_QUES: _register_bits(QuestionableBit),
    CommandId.STAT_QUES_COND: _register_bits(QuestionableBit),
    CommandId.STAT_QUES_ENAB: _mask("questionable_enable"),
    CommandId.MEAS_SPE: lambda m, c, r, p: m.check_speed(r),
    CommandId.MEAS_SPE_RIPP: _ripple,
    CommandId.MEAS_VOLT: lambda m, c, r, p: m.check_voltage(r),
    CommandId.MEAS_FREQ: lambda m, c, r, p: _check_produced(m, r),
    CommandId.MEAS_PHAS: _phase,
    CommandId.MEAS_TEMP: _temperature,
    CommandId.MEAS_TORQ: _finite,
    CommandId.MEAS_POW: _finite,
    CommandId.MEAS_CURR: _finite,
    CommandId.MEAS_CURR_AC: _finite,
}


def _check_produced(model: DriveModel, reply: str) -> None:
    assert _number(reply) == model.produced(model.settings.frequency_hz), reply
