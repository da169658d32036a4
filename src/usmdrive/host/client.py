"""A typed host client for the drive controller's SCPI serial protocol, over pyserial."""

from __future__ import annotations

import enum
import math
import re
import time
from dataclasses import dataclass, field
from types import TracebackType
from typing import TypeVar

import serial

from usmdrive.errors import UsageError
from usmdrive.host.errors import (
    DriveConnectionError,
    DriveError,
    DriveProtocolError,
    DriveTimeout,
)
from usmdrive.host.replies import (
    Identity,
    parse_bool,
    parse_error_reply,
    parse_float,
    parse_identity,
    parse_int,
)
from usmdrive.modes import Direction, Mode

#: the query that pops the oldest entry of the drive's error queue
ERROR_QUERY = "SYST:ERR?"
#: pause after opening the port before the first command, s (see __init__)
SETTLE_AFTER_OPEN_S = 0.005

#: the drive's error queue holds at least 16 entries; drain no more than this per call
_MAX_DRAIN = 64

#: header of an error-queue query in any accepted spelling
_ERROR_HEADER = re.compile(r"^:?SYST(EM)?:ERR(OR)?(:NEXT)?\?$", re.IGNORECASE)

_E = TypeVar("_E", bound=enum.Enum)


class Vibrator(enum.Enum):
    """Which vibrator a per-vibrator measurement refers to (SCPI short form)."""

    STAT = "STAT"  #: the stator
    ROT = "ROT"  #: the rotor


@dataclass
class Exchange:
    """What one typed line produced: its reply lines and the errors it queued."""

    queries: int = 0  #: queries the line contained (each owes one reply unless it errored)
    replies: list[str] = field(default_factory=list)
    errors: list[tuple[int, str]] = field(default_factory=list)


def _number(value: float) -> str:
    """A finite number in a form the drive parses (shortest round-trip decimal)."""
    if isinstance(value, bool):
        raise UsageError("expected a number, got a bool")
    try:
        number = float(value)
    except (TypeError, ValueError) as exc:
        raise UsageError(f"expected a number, got {value!r}") from exc
    if not math.isfinite(number):
        raise UsageError(f"expected a finite number, got {value!r}")
    return repr(number)


def _enum(kind: type[_E], value: _E | str) -> _E:
    try:
        return value if isinstance(value, kind) else kind(str(value).upper())
    except ValueError as exc:
        choices = ", ".join(m.value for m in kind)
        raise UsageError(f"expected one of {choices}, got {value!r}") from exc


def _on_off(on: bool) -> str:
    return "ON" if on else "OFF"


def _query_headers(line: str) -> list[str]:
    """Headers of the queries in one command line (``;``-separated)."""
    headers = []
    for part in line.split(";"):
        words = part.split(None, 1)
        if words and words[0].endswith("?"):
            headers.append(words[0])
    return headers


class DriveClient:
    """The drive controller as a host sees it through its serial port.

    Parameters
    ----------
    port : str
        A serial port path (``/dev/pts/3``, a ``--link`` path) or a pyserial URL
        (``loop://`` and friends).
    timeout : float
        Seconds to wait for a reply line before :class:`DriveTimeout`.
    baudrate : int
        Line rate, bit/s (a pty ignores it; a real adapter does not).
    check : bool
        Default for every call's ``check``: follow each command with ``SYST:ERR?``
        and raise :class:`DriveError` if the drive queued an error.

    Notes
    -----
    A query that errors sends no reply, so a checked query sends the query and
    ``SYST:ERR?`` back to back: if the first line back has the error-reply form
    ``<int>,"<text>"`` the query produced nothing and that line is the error.
    A stale error queued by an earlier unchecked command surfaces at the next
    checked call, since the queue pops oldest first.
    """

    def __init__(self, port: str, *, timeout: float = 2.0, baudrate: int = 115200,
                 check: bool = True) -> None:
        try:
            link = serial.serial_for_url(port, baudrate=baudrate, timeout=timeout,
                                         write_timeout=timeout)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise DriveConnectionError(f"cannot open serial port {port}: {exc}") from exc
        # The emulator discards the half line of a host that left when it sees the
        # close; a host that writes within a millisecond of reopening could still be
        # glued to it (PROTOCOL.md section 1): give it that moment.
        time.sleep(SETTLE_AFTER_OPEN_S)
        self._attach(link, check)

    @classmethod
    def over(cls, link: serial.SerialBase, *, check: bool = True) -> DriveClient:
        """A client over an already open pyserial port (its timeout is used)."""
        client = cls.__new__(cls)
        client._attach(link, check)
        return client

    def _attach(self, link: serial.SerialBase, check: bool) -> None:
        self._serial = link
        self.check = check
        link.reset_input_buffer()  # stale replies from an earlier session

    # -- lifecycle ------------------------------------------------------------------

    @property
    def serial(self) -> serial.SerialBase:
        """The underlying pyserial port."""
        return self._serial

    @property
    def timeout(self) -> float | None:
        """Seconds to wait for a reply line."""
        return self._serial.timeout

    def close(self) -> None:
        """Close the serial port; idempotent."""
        self._serial.close()

    def __enter__(self) -> DriveClient:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- raw lines ------------------------------------------------------------------

    def _send(self, *lines: str) -> None:
        payload = "".join(f"{line}\n" for line in lines)
        try:
            self._serial.write(payload.encode("ascii"))
            self._serial.flush()
        except UnicodeEncodeError as exc:
            raise UsageError(f"commands are ASCII only: {lines!r}") from exc
        except serial.SerialTimeoutException as exc:
            raise DriveTimeout(f"could not send {lines!r} within {self.timeout} s") from exc
        except (serial.SerialException, OSError) as exc:
            raise DriveConnectionError(f"writing to the port failed: {exc}") from exc

    def _readline(self, waiting_for: str) -> str:
        try:
            raw = self._serial.read_until(b"\n")
        except (serial.SerialException, OSError) as exc:
            raise DriveConnectionError(f"reading from the port failed: {exc}") from exc
        if not raw.endswith(b"\n"):
            got = f" (got {raw!r} so far)" if raw else ""
            raise DriveTimeout(f"no reply to {waiting_for!r} within {self.timeout} s{got}")
        return raw.decode("ascii", errors="replace").rstrip("\r\n")

    def _error_reply(self, line: str, waiting_for: str) -> tuple[int, str]:
        parsed = parse_error_reply(line)
        if parsed is None:
            raise DriveProtocolError(
                f"expected an error-queue reply after {waiting_for!r}, got {line!r}")
        return parsed

    def _raise_for(self, first: tuple[int, str]) -> None:
        if first[0] == 0:
            return
        code, text = first
        raise DriveError(code, text, self.drain_errors())

    def _checks(self, check: bool | None) -> bool:
        return self.check if check is None else check

    def write(self, command: str, *, check: bool | None = None) -> None:
        """Send a set command (no reply expected).

        With ``check`` (the client's default unless given), ``SYST:ERR?`` follows and
        a non-zero answer raises :class:`DriveError`. A line containing a query is
        refused (its reply would be left unread): use :meth:`query` or :meth:`exchange`.
        """
        if _query_headers(command):
            raise UsageError(f"{command!r} contains a query; use query() or exchange()")
        if not self._checks(check):
            self._send(command)
            return
        self._send(command, ERROR_QUERY)
        self._raise_for(self._error_reply(self._readline(ERROR_QUERY), command))

    def query(self, command: str, *, check: bool | None = None) -> str:
        """Send a query and return its reply line (without the LF).

        Raises
        ------
        DriveError
            With ``check``: the query errored (it replied nothing) or an earlier
            error was still queued.
        DriveTimeout
            No complete reply line within the timeout.
        """
        if not self._checks(check):
            self._send(command)
            return self._readline(command)
        self._send(command, ERROR_QUERY)
        first = self._readline(command)
        if parse_error_reply(first) is not None and not _ERROR_HEADER.match(command.strip()):
            # The query replied nothing: this line is SYST:ERR?'s answer.
            code, text = self._error_reply(first, command)
            if code == 0:
                raise DriveProtocolError(f"{command!r} sent no reply yet queued no error")
            raise DriveError(code, text, self.drain_errors())
        self._raise_for(self._error_reply(self._readline(ERROR_QUERY), command))
        return first

    def next_error(self) -> tuple[int, str]:
        """Pop the oldest error: ``(0, "No error")`` when the queue is empty."""
        return self._error_reply(self.query(ERROR_QUERY, check=False), ERROR_QUERY)

    def drain_errors(self) -> list[tuple[int, str]]:
        """Pop every queued error (oldest first) until the drive says ``0``."""
        errors = []
        for _ in range(_MAX_DRAIN):
            entry = self.next_error()
            if entry[0] == 0:
                break
            errors.append(entry)
        return errors

    def exchange(self, line: str) -> Exchange:
        """Send one line as typed (any commands, ``;``-separated) and collect the outcome.

        The line is followed by ``SYST:ERR?``; replies are read until that query's
        answer, which is told apart from the line's own replies by counting the
        error-queue queries the line itself contains. Remaining errors are drained.
        """
        headers = _query_headers(line)
        own_error_queries = sum(1 for h in headers if _ERROR_HEADER.match(h))
        self._send(line, ERROR_QUERY)
        result = Exchange(queries=len(headers))
        seen_error_replies = 0
        while True:
            reply = self._readline(line)
            if parse_error_reply(reply) is not None:
                seen_error_replies += 1
                if seen_error_replies > own_error_queries:
                    sentinel = self._error_reply(reply, ERROR_QUERY)
                    break
            result.replies.append(reply)
        if sentinel[0] != 0:
            result.errors = [sentinel, *self.drain_errors()]
        return result

    # -- IEEE 488.2 common commands -------------------------------------------------

    def idn(self) -> Identity:
        """``*IDN?``: manufacturer, model, serial number, firmware version."""
        return parse_identity(self.query("*IDN?"))

    def reset(self) -> None:
        """``*RST``: defaults (output off, 47500 Hz, 0°, 300 Vpp, STAT, FWD, …), motor at rest."""
        self.write("*RST")

    def clear_status(self) -> None:
        """``*CLS``: clear the error queue and status bytes."""
        self.write("*CLS")

    def opc(self) -> bool:
        """``*OPC?``: True once every earlier command is done."""
        return parse_bool(self.query("*OPC?"))

    def esr(self) -> int:
        """``*ESR?``: the standard event status register."""
        return parse_int(self.query("*ESR?"))

    def stb(self) -> int:
        """``*STB?``: the status byte."""
        return parse_int(self.query("*STB?"))

    # -- SYSTem ---------------------------------------------------------------------

    def time(self) -> float:
        """``SYST:TIME?``: simulated time since start or ``*RST``, s."""
        return parse_float(self.query("SYST:TIME?"))

    def step(self, seconds: float) -> None:
        """``SYST:STEP``: advance virtual time by ``seconds`` (0 < s ≤ 60; virtual clock)."""
        self.write(f"SYST:STEP {_number(seconds)}")

    def set_power(self, on: bool) -> None:
        """``SYST:POW ON|OFF``: the 12 V bridge supply hard switch."""
        self.write(f"SYST:POW {_on_off(on)}")

    def power(self) -> bool:
        """``SYST:POW?``: whether the bridge supply is on."""
        return parse_bool(self.query("SYST:POW?"))

    def overruns(self) -> int:
        """``SYST:OVER?``: engine steps that missed their wall-clock deadline (real clock)."""
        return parse_int(self.query("SYST:OVER?"))

    # -- SOURce, MODE, DIRection, OUTPut, LOAD --------------------------------------

    def set_frequency(self, hz: float) -> None:
        """``FREQ``: drive frequency, Hz (40000–60000)."""
        self.write(f"FREQ {_number(hz)}")

    def frequency(self) -> float:
        """``FREQ?``: the frequency actually produced after PWM quantisation, Hz."""
        return parse_float(self.query("FREQ?"))

    def set_phase(self, degrees: float) -> None:
        """``PHAS``: phase φ of the rotor signals A′, B′ against A, B, degrees (−180–180)."""
        self.write(f"PHAS {_number(degrees)}")

    def phase(self) -> float:
        """``PHAS?``: phase φ, degrees."""
        return parse_float(self.query("PHAS?"))

    def set_voltage(self, vpp: float) -> None:
        """``VOLT``: target drive amplitude at the piezo groups, V peak to peak (0–350)."""
        self.write(f"VOLT {_number(vpp)}")

    def voltage(self) -> float:
        """``VOLT?``: target drive amplitude, V peak to peak."""
        return parse_float(self.query("VOLT?"))

    def set_mode(self, mode: Mode | str) -> None:
        """``MODE``: STAT, ROT, DUAL or DIFF."""
        self.write(f"MODE {_enum(Mode, mode).value}")

    def mode(self) -> Mode:
        """``MODE?``: the operating mode."""
        return self._parse_enum(Mode, self.query("MODE?"))

    def set_direction(self, direction: Direction | str) -> None:
        """``DIR``: FWD or REV."""
        self.write(f"DIR {_enum(Direction, direction).value}")

    def direction(self) -> Direction:
        """``DIR?``: the direction of rotation."""
        return self._parse_enum(Direction, self.query("DIR?"))

    def set_output(self, on: bool) -> None:
        """``OUTP ON|OFF``: soft start or soft stop over the ramp time."""
        self.write(f"OUTP {_on_off(on)}")

    def output(self) -> bool:
        """``OUTP?``: whether the output is on."""
        return parse_bool(self.query("OUTP?"))

    def set_ramp(self, seconds: float) -> None:
        """``OUTP:RAMP``: soft start/stop ramp time, s (0–10; 0 is a hard start)."""
        self.write(f"OUTP:RAMP {_number(seconds)}")

    def ramp(self) -> float:
        """``OUTP:RAMP?``: soft start/stop ramp time, s."""
        return parse_float(self.query("OUTP:RAMP?"))

    def set_load_torque(self, newton_metres: float) -> None:
        """``LOAD:TORQ``: braking torque of the bench dynamometer, N·m (0–2)."""
        self.write(f"LOAD:TORQ {_number(newton_metres)}")

    def load_torque(self) -> float:
        """``LOAD:TORQ?``: braking torque setting, N·m."""
        return parse_float(self.query("LOAD:TORQ?"))

    # -- MEASure --------------------------------------------------------------------

    def measure_speed(self) -> float:
        """``MEAS:SPE?``: rotor speed from the velocimeter, rpm (signed)."""
        return parse_float(self.query("MEAS:SPE?"))

    def measure_torque(self) -> float:
        """``MEAS:TORQ?``: shaft torque at the dynamometer, N·m."""
        return parse_float(self.query("MEAS:TORQ?"))

    def measure_power(self) -> float:
        """``MEAS:POW?``: mechanical output power, W."""
        return parse_float(self.query("MEAS:POW?"))

    def measure_current(self, vibrator: Vibrator | str | None = None) -> float:
        """``MEAS:CURR? [STAT|ROT]``: bridge current from the I2C sensor, A."""
        return parse_float(self.query(self._per_vibrator("MEAS:CURR?", vibrator)))

    def measure_frequency(self) -> float:
        """``MEAS:FREQ?``: frequency actually produced, Hz."""
        return parse_float(self.query("MEAS:FREQ?"))

    def measure_phase(self, vibrator: Vibrator | str | None = None) -> float:
        """``MEAS:PHAS? [STAT|ROT]``: bridge current phase against drive voltage, degrees."""
        return parse_float(self.query(self._per_vibrator("MEAS:PHAS?", vibrator)))

    def measure_temperature(self, vibrator: Vibrator | str | None = None) -> float:
        """``MEAS:TEMP? [STAT|ROT]``: vibrator temperature, °C."""
        return parse_float(self.query(self._per_vibrator("MEAS:TEMP?", vibrator)))

    def measure_voltage(self, vibrator: Vibrator | str | None = None) -> float:
        """``MEAS:VOLT? [STAT|ROT]``: amplitude at piezo group A or A', Vpp."""
        return parse_float(self.query(self._per_vibrator("MEAS:VOLT?", vibrator)))

    def measure_ac_current(self, vibrator: Vibrator | str | None = None) -> float:
        """``MEAS:CURR:AC? [STAT|ROT]``: current amplitude into group A or A', A peak."""
        return parse_float(self.query(self._per_vibrator("MEAS:CURR:AC?", vibrator)))

    # -- helpers --------------------------------------------------------------------

    @staticmethod
    def _per_vibrator(header: str, vibrator: Vibrator | str | None) -> str:
        if vibrator is None:
            return header
        return f"{header} {_enum(Vibrator, vibrator).value}"

    @staticmethod
    def _parse_enum(kind: type[_E], line: str) -> _E:
        try:
            return kind(line.strip().upper())
        except ValueError as exc:
            raise DriveProtocolError(f"unexpected {kind.__name__} reply {line!r}") from exc
