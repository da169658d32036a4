"""IEEE 488.2 and SCPI-99 status reporting.

The standard event status register and the status byte (IEEE 488.2), and the SCPI-99
operation and questionable status registers: each a condition register (the present
state, set by the device), an event register that latches the condition's transitions
(a rising edge by default; cleared when read and by ``*CLS``) and an enable mask whose
``event & enable`` is summarised into the status byte (QUES bit 3, OPER bit 7).
"""

from __future__ import annotations

import enum

from usmdrive.protocol.errors import ErrorCode


class EventBit(enum.IntFlag):
    """Bits of the standard event status register (ESR)."""

    OPC = 1 << 0  #: operation complete (set by ``*OPC``)
    QYE = 1 << 2  #: query error (-4xx)
    DDE = 1 << 3  #: device-dependent error (-3xx and positive codes)
    EXE = 1 << 4  #: execution error (-2xx)
    CME = 1 << 5  #: command error (-1xx)
    PON = 1 << 7  #: power on


class StatusBit(enum.IntFlag):
    """Bits of the status byte (STB)."""

    EAV = 1 << 2  #: error/event queue not empty
    QUES = 1 << 3  #: questionable status summary: its event & enable is not zero
    MAV = 1 << 4  #: message available: a reply of the current line not yet sent
    ESB = 1 << 5  #: event status bit: ESR & ESE is not zero
    MSS = 1 << 6  #: master summary status: STB & SRE (bit 6 excluded) is not zero
    OPER = 1 << 7  #: operation status summary: its event & enable is not zero


class OperationBit(enum.IntFlag):
    """Bits of the SCPI-99 operation status register (8-12 are the device's own)."""

    SETTLING = 1 << 1  #: SCPI SETTling: full amplitude reached, the drive still settling
    RAMPING = 1 << 8  #: a soft start, soft stop or mode change is ramping the amplitude
    TRACKING_READY = 1 << 9  #: settled at full amplitude, rotor turning, nothing questionable


class QuestionableBit(enum.IntFlag):
    """Bits of the SCPI-99 questionable status register (9-12 are the device's own)."""

    CURRENT = 1 << 1  #: SCPI CURRent: the overcurrent protection has tripped
    POWER = 1 << 3  #: SCPI POWer: bus sag, the 12 V bus below the undervoltage threshold
    TEMPERATURE = 1 << 4  #: SCPI TEMPerature: a vibrator above its temperature limit
    SENSOR = 1 << 9  #: a current sensor not answering or its reading frozen
    PULLED_OUT = 1 << 10  #: full amplitude, yet the rotor has stood still (pulled out)


#: SCPI-99: bit 15 of the status registers is always 0
REGISTER_MASK = 0x7FFF


class ConditionRegister:
    """A SCPI-99 status register: condition, transition filters, event, enable.

    The device calls :meth:`update` with the present condition as often as it looks
    (the firmware: every control period); the event register latches the bits that
    rose (positive transition filter all ones, negative all zeros, as after
    ``STATus:PRESet``), so a condition that came and went between two reads is still
    seen once.
    """

    def __init__(self) -> None:
        self.condition = 0
        self.event = 0
        self.enable = 0
        self.positive = REGISTER_MASK
        self.negative = 0

    def update(self, condition: int) -> None:
        """Set the condition register; latch its filtered transitions into the event."""
        condition &= REGISTER_MASK
        rose = condition & ~self.condition
        fell = self.condition & ~condition
        self.event |= (rose & self.positive) | (fell & self.negative)
        self.condition = condition

    def read_event(self) -> int:
        """``STATus:...[:EVENt]?``: the event register; reading clears it."""
        value, self.event = self.event, 0
        return value

    def summary(self) -> bool:
        """The summary bit this register gives the status byte: event & enable."""
        return bool(self.event & self.enable)

    def clear(self) -> None:
        """``*CLS``: clear the event register."""
        self.event = 0

    def preset(self) -> None:
        """``STATus:PRESet``: enable 0, transitions filtered to rising edges."""
        self.enable = 0
        self.positive = REGISTER_MASK
        self.negative = 0


def event_bit_for(code: int) -> EventBit | None:
    """The ESR bit an error of ``code`` sets (None for 0 and unclassified codes)."""
    if code > 0 or -399 <= code <= -300:
        return EventBit.DDE
    if -199 <= code <= -100:
        return EventBit.CME
    if -299 <= code <= -200:
        return EventBit.EXE
    if -499 <= code <= -400:
        return EventBit.QYE
    return None


class StatusRegisters:
    """ESR with its enable mask ESE, and the service request enable mask SRE.

    A new instance is a device that has just been powered on: ``PON`` is set.

    Parameters
    ----------
    operation, questionable : ConditionRegister, optional
        The device's SCPI operation and questionable registers (the device updates
        their conditions); fresh ones that stay 0 if omitted.
    """

    def __init__(
        self,
        operation: ConditionRegister | None = None,
        questionable: ConditionRegister | None = None,
    ) -> None:
        self._esr = int(EventBit.PON)
        self.ese = 0
        self.sre = 0
        self.operation = operation if operation is not None else ConditionRegister()
        self.questionable = questionable if questionable is not None else ConditionRegister()

    @property
    def esr(self) -> int:
        """The standard event status register, without clearing it."""
        return self._esr

    def record_error(self, code: int) -> None:
        """Set the ESR bit that belongs to the class of error ``code``."""
        if code == ErrorCode.NO_ERROR:
            return
        bit = event_bit_for(code)
        if bit is not None:
            self._esr |= int(bit)

    def operation_complete(self) -> None:
        """``*OPC``: every earlier command is done, so OPC is set at once."""
        self._esr |= int(EventBit.OPC)

    def read_and_clear_esr(self) -> int:
        """``*ESR?``: the register's value; reading clears it."""
        value, self._esr = self._esr, 0
        return value

    def clear(self) -> None:
        """``*CLS``: clear the event registers (the enable masks are kept)."""
        self._esr = 0
        self.operation.clear()
        self.questionable.clear()

    def status_byte(self, *, errors_pending: bool, message_available: bool) -> int:
        """``*STB?``: the status byte with the summary bits computed now."""
        stb = 0
        if errors_pending:
            stb |= int(StatusBit.EAV)
        if self.questionable.summary():
            stb |= int(StatusBit.QUES)
        if self.operation.summary():
            stb |= int(StatusBit.OPER)
        if message_available:
            stb |= int(StatusBit.MAV)
        if self._esr & self.ese:
            stb |= int(StatusBit.ESB)
        if stb & self.sre & ~int(StatusBit.MSS):
            stb |= int(StatusBit.MSS)
        return stb
