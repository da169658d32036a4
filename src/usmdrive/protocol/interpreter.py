"""The SCPI interpreter: bytes in, reply bytes out, commands to an instrument.

It owns only protocol state: the partial input line, the error queue and the IEEE
488.2 status registers. Device state lives in the :class:`Instrument` (the firmware
model), which executes every command except the ones about that protocol state.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from typing import Protocol, runtime_checkable

from usmdrive.protocol.arguments import Limit, NumericParam
from usmdrive.protocol.commands import SPECS, Command, CommandId
from usmdrive.protocol.errors import ErrorCode, ErrorQueue, ScpiError
from usmdrive.protocol.formatting import format_error, format_reply, format_response_message
from usmdrive.protocol.framer import MAX_LINE, Frame, FrameKind, decode
from usmdrive.protocol.parser import parse_line
from usmdrive.protocol.status import ConditionRegister, StatusBit, StatusRegisters

_log = logging.getLogger(__name__)

#: bytes appended to the line buffer at a time, so a huge chunk never makes it huge
_PIECE = 1024

#: the SCPI version ``SYST:VERS?`` reports
SCPI_VERSION = "1999.0"

#: the SCPI-99 STATus subsystem (the registers' conditions come from the instrument)
_STATUS_REGISTER_COMMANDS = frozenset(
    {CommandId.STAT_OPER, CommandId.STAT_OPER_COND, CommandId.STAT_OPER_ENAB,
     CommandId.STAT_QUES, CommandId.STAT_QUES_COND, CommandId.STAT_QUES_ENAB,
     CommandId.STAT_PRES}
)

#: commands about the interpreter's own state, never passed to the instrument
LOCAL_COMMANDS = frozenset(
    {
        CommandId.CLS,
        CommandId.OPC,
        CommandId.WAI,
        CommandId.ESR,
        CommandId.STB,
        CommandId.ESE,
        CommandId.SRE,
        CommandId.SYST_ERR,
        CommandId.SYST_ERR_COUN,
        CommandId.SYST_ERR_ALL,
        CommandId.SYST_VERS,
        CommandId.SYST_ECHO,
    }
) | _STATUS_REGISTER_COMMANDS


@runtime_checkable
class Instrument(Protocol):
    """What the interpreter drives: the firmware model, or a test double."""

    def execute(self, command: Command) -> object | None:
        """Execute one command.

        Returns
        -------
        object or None
            For a query its value: int, float, bool, str, an Enum whose ``value`` is
            the short form, or a tuple of those. None for a set command.

        Raises
        ------
        ScpiError
            For an execution error, e.g. -221 "Settings conflict".
        """
        ...

    def device_errors(self) -> list[tuple[int, str]]:
        """Device-specific errors raised since the last call, oldest first (taken away)."""
        ...


#: local commands that read or clear the instrument's condition registers
_CONDITION_COMMANDS = _STATUS_REGISTER_COMMANDS | {CommandId.STB, CommandId.CLS}


@runtime_checkable
class SharesState(Protocol):
    """An instrument whose state another thread also changes (an engine thread's ticks)."""

    def holding(self) -> AbstractContextManager[object]:
        """Hold the instrument's state still while the context lasts."""
        ...


@runtime_checkable
class ReportsConditions(Protocol):
    """An instrument that keeps the SCPI operation and questionable conditions."""

    def condition_registers(self) -> tuple[ConditionRegister, ConditionRegister]:
        """The operation and the questionable register, whose conditions it updates."""
        ...


class Interpreter:
    """Feeds bytes through framer and parser, runs the commands, formats the replies.

    Parameters
    ----------
    instrument : Instrument
        Executes the device commands.
    max_line : int
        Longest accepted line, bytes, terminator excluded.
    queue_size : int
        Error queue capacity, entries (at least 16 for the contract).
    on_frame : callable, optional
        Called with every framed line (including overrun and invalid-character
        frames) before it runs; it must not raise.

    Notes
    -----
    One interpreter serves one link and is not thread-safe: call ``feed`` and
    ``push_device_error`` from one thread. An instrument whose state another thread
    changes (:class:`SharesState`) is held while a status command reads or clears its
    condition registers; its ``execute`` and ``device_errors`` are its own to guard.
    """

    def __init__(
        self, instrument: Instrument, *, max_line: int = MAX_LINE, queue_size: int = 16,
        on_frame: Callable[[Frame], None] | None = None,
    ) -> None:
        if max_line < 1:
            raise ValueError(f"max_line must be positive, got {max_line}")
        self._instrument = instrument
        #: told of every framed line before it runs (a telemetry log, say)
        self._on_frame = on_frame
        self._max_line = max_line
        self._queue = ErrorQueue(queue_size)
        registers = (instrument.condition_registers()
                     if isinstance(instrument, ReportsConditions) else (None, None))
        self._status = StatusRegisters(*registers)
        self._hold = instrument.holding if isinstance(instrument, SharesState) else nullcontext
        self._pending = bytearray()

    @property
    def error_queue(self) -> ErrorQueue:
        """The error queue (for inspection; the host reads it with ``SYST:ERR?``)."""
        return self._queue

    @property
    def status(self) -> StatusRegisters:
        """The IEEE 488.2 status registers."""
        return self._status

    @property
    def buffered(self) -> int:
        """Bytes of an unterminated line held, at most ``max_line + 2``."""
        return len(self._pending)

    def discard_input(self) -> None:
        """Forget a partial line (for example when the host closes the port)."""
        self._pending.clear()

    def feed(self, data: bytes) -> bytes:
        """Process received bytes; return the replies of every line completed in them.

        Never raises for any input: bad input ends up on the error queue.
        """
        replies: list[bytes] = []
        for start in range(0, len(data), _PIECE):
            self._pending += data[start : start + _PIECE]
            while True:
                used, frame = decode(self._pending, max_line=self._max_line)
                if used == 0:
                    break
                del self._pending[:used]
                if frame is not None:
                    if self._on_frame is not None:
                        self._on_frame(frame)
                    replies.extend(self._run_line(frame))
        return b"".join(replies)

    def push_device_error(self, code: int, text: str) -> None:
        """Queue an error (and set its ESR bit); code 0 is ignored."""
        if code == 0:
            return
        self._queue.push(code, text)
        self._status.record_error(code)

    def _push(self, error: ScpiError) -> None:
        self.push_device_error(error.code, error.text)

    def _internal_error(self, exc: Exception) -> None:
        _log.warning("instrument failed; reported as error 100", exc_info=exc)
        self._push(ScpiError(int(ErrorCode.INTERNAL_FIRMWARE_ERROR)))

    def _collect_device_errors(self) -> None:
        try:
            raised = list(self._instrument.device_errors())
            for code, text in raised:
                self.push_device_error(int(code), str(text))
        except Exception as exc:  # a firmware bug must not stop the port
            self._internal_error(exc)

    def _run_line(self, frame: Frame) -> list[bytes]:
        self._collect_device_errors()
        if frame.kind is FrameKind.OVERRUN:
            self._push(ScpiError(int(ErrorCode.INPUT_BUFFER_OVERRUN)))
            return []
        if frame.kind is FrameKind.INVALID:
            self._push(ScpiError(int(ErrorCode.INVALID_CHARACTER)))
            return []
        # IEEE 488.2 section 8.4: the replies of one line are one response message.
        units: list[str] = []
        for item in parse_line(frame.text):
            if isinstance(item, ScpiError):
                self._push(item)
                continue
            reply = self._run_command(item, replies_pending=bool(units))
            if reply is not None:
                units.append(reply)
        message = format_response_message(units)
        return [message] if message else []

    def _run_command(self, command: Command, *, replies_pending: bool) -> str | None:
        try:
            if command.id in _CONDITION_COMMANDS:
                with self._hold():  # the device updates the conditions every tick
                    value = self._run_local(command, replies_pending=replies_pending)
            elif command.id in LOCAL_COMMANDS:
                value = self._run_local(command, replies_pending=replies_pending)
            elif command.query and command.args and isinstance(command.args[0], Limit):
                value = self._limit(command)
            else:
                value = self._instrument.execute(command)
            if not command.query:
                return None
            if value is None:
                raise TypeError(f"query {command.id.value}? returned no value")
            return format_reply(value)
        except ScpiError as exc:
            self._push(exc)
        except Exception as exc:  # a firmware bug must not stop the port
            self._internal_error(exc)
        return None

    @staticmethod
    def _limit(command: Command) -> float | int:
        param = SPECS[command.id].param
        assert isinstance(param, NumericParam)
        limit = command.args[0]
        assert isinstance(limit, Limit)
        return param.limit(limit)

    def _run_local(self, command: Command, *, replies_pending: bool) -> object | None:
        cid = command.id
        if cid in (CommandId.SYST_ERR, CommandId.SYST_ERR_COUN, CommandId.SYST_ERR_ALL,
                   CommandId.ESR, CommandId.STB, CommandId.CLS):
            self._collect_device_errors()
        if cid is CommandId.CLS:
            self._queue.clear()
            self._status.clear()
        elif cid is CommandId.OPC:
            if command.query:
                return 1
            self._status.operation_complete()
        elif cid is CommandId.ESR:
            return self._status.read_and_clear_esr()
        elif cid is CommandId.STB:
            return self._status.status_byte(
                errors_pending=len(self._queue) > 0, message_available=replies_pending
            )
        elif cid is CommandId.ESE:
            if command.query:
                return self._status.ese
            self._status.ese = int(command.args[0])  # type: ignore[call-overload]
        elif cid is CommandId.SRE:
            if command.query:
                return self._status.sre
            # IEEE 488.2: bit 6 of the service request enable register is always 0.
            sre = int(command.args[0]) & ~int(StatusBit.MSS)  # type: ignore[call-overload]
            self._status.sre = sre
        elif cid is CommandId.SYST_ERR:
            return format_error(*self._queue.pop())
        elif cid is CommandId.SYST_ERR_COUN:
            return len(self._queue)
        elif cid is CommandId.SYST_ERR_ALL:
            entries = self._queue.pop_all() or [self._queue.pop()]
            return ",".join(format_error(code, text) for code, text in entries)
        elif cid is CommandId.SYST_VERS:
            return SCPI_VERSION
        elif cid is CommandId.SYST_ECHO:
            return int(command.args[0]) if command.args else 0  # type: ignore[call-overload]
        elif cid in _STATUS_REGISTER_COMMANDS:
            return self._run_status(command)
        return None  # *WAI: every earlier command is already done

    def _run_status(self, command: Command) -> int | None:
        """The SCPI-99 ``STATus`` subsystem: event, condition, enable, preset."""
        cid = command.id
        if cid is CommandId.STAT_PRES:
            self._status.operation.preset()
            self._status.questionable.preset()
            return None
        operation = cid in (CommandId.STAT_OPER, CommandId.STAT_OPER_COND,
                            CommandId.STAT_OPER_ENAB)
        register = self._status.operation if operation else self._status.questionable
        if cid in (CommandId.STAT_OPER, CommandId.STAT_QUES):
            return register.read_event()
        if cid in (CommandId.STAT_OPER_COND, CommandId.STAT_QUES_COND):
            return register.condition
        if command.query:
            return register.enable
        register.enable = int(command.args[0])  # type: ignore[call-overload]
        return None

