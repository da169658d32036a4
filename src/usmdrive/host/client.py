"""A typed host client for the drive controller's SCPI serial protocol, over pyserial."""

from __future__ import annotations

import contextlib
import enum
import itertools
import math
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from types import TracebackType
from typing import TypeVar

import serial

from usmdrive.errors import UsageError
from usmdrive.host.errors import (
    ClockMismatchError,
    DriveConnectionError,
    DriveError,
    DriveProtocolError,
    DriveTimeout,
)
from usmdrive.host.lines import LineReader, write_port
from usmdrive.host.replies import (
    Identity,
    parse_bool,
    parse_error_reply,
    parse_float,
    parse_identity,
    parse_int,
    split_units,
)
from usmdrive.modes import Direction, Mode

#: the query that pops the oldest entry of the drive's error queue
ERROR_QUERY = "SYST:ERR?"
#: the query that replies the marker it is given (resynchronisation, PROTOCOL.md 6.2)
ECHO_QUERY = ":SYST:ECHO?"
#: the drive's clock kinds as ``SYST:CLOC?`` names them
CLOCK_REAL, CLOCK_VIRTUAL = "REAL", "VIRT"

#: the longest line the drive runs, bytes without the line end (PROTOCOL.md section 2)
MAX_LINE_BYTES = 256

#: the drive's error queue holds at least 16 entries; drain no more than this per call
_MAX_DRAIN = 64
#: markers are drawn above this, so none equals a small reply such as ``1``
_MARKER_FLOOR = 100_000_000
#: and stay below the drive's largest marker
_MARKER_CEILING = 2_147_483_647

_E = TypeVar("_E", bound=enum.Enum)


class Vibrator(enum.Enum):
    """Which vibrator a per-vibrator measurement refers to (SCPI short form)."""

    STAT = "STAT"  #: the stator
    ROT = "ROT"  #: the rotor


@dataclass
class Exchange:
    """What one typed line produced: its response message and the errors it queued.

    Attributes
    ----------
    queries : int
        Queries the line contained (each gives one unit unless it errored).
    message : str or None
        The line's response message as the drive sent it (units joined by ``;``);
        None when no query of the line produced a value.
    replies : list of str
        The message's response units, in the order of the queries that succeeded.
    errors : list of (int, str)
        Errors the line queued (and any queued before it), oldest first.
    """

    queries: int = 0
    message: str | None = None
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


def frequency_command(hz: float) -> str:
    """The set command for a drive frequency of ``hz``, Hz (``FREQ 47500.0``)."""
    return f"FREQ {_number(hz)}"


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


def _checked_units(line: str, message: str | None, *, sentinel: bool = False) -> list[str]:
    """The response units of ``message``, refused if there are more than ``line`` has
    queries (plus the error query appended to it, with ``sentinel``): such a message
    answers another line (one joined to the stale half of a departed host's, say), not
    this one. Fewer is allowed: a query that errors replies nothing."""
    if message is None:
        return []
    found = split_units(message)
    units, queries = len(found), len(_query_headers(line))
    if units > queries + sentinel:
        asked = f"{queries} quer{'y' if queries == 1 else 'ies'}"
        if sentinel:
            asked += " and the error query"
        raise DriveProtocolError(
            f"{line!r} asked {asked} but was answered by {units} unit"
            f"{'' if units == 1 else 's'}: {message!r}"
        )
    return found


def _runs_whole(line: str) -> bool:
    """Whether the drive runs ``line`` rather than discard it whole (too long, or a byte
    outside printable ASCII and TAB), so a sentinel appended to it always answers."""
    return len(line) <= MAX_LINE_BYTES and all(" " <= c <= "~" or c == "\t" for c in line)


def _may_reply_like_the_error_queue(line: str) -> bool:
    """Whether a reply of ``line`` could have the form ``<int>,"<text>"`` (an ERRor query,
    in any spelling or through the header path)."""
    return "ERR" in line.upper()


def clock_mismatch(
    drive_clock: str, virtual: bool, flag: str = "--virtual", advice: str | None = None
) -> str | None:
    """The sentence that refuses a run whose clock is not the drive's, or None if they agree.

    Parameters
    ----------
    drive_clock : str
        What ``SYST:CLOC?`` replied: ``REAL`` or ``VIRT``.
    virtual : bool
        Whether the run expects the virtual clock (advanced with ``SYST:STEP``).
    flag : str
        The option that selects the virtual clock for this run (``--virtual``).
    advice : str, optional
        What to do instead of the default (add or drop ``flag``).
    """
    drive_virtual = drive_clock == CLOCK_VIRTUAL
    if drive_virtual == virtual:
        return None
    if drive_virtual:
        return (
            f"the drive runs the virtual clock (SYST:CLOC? {drive_clock}) but this run "
            "expects the real clock: simulated time would never advance; "
            f"{advice or 'add ' + flag}"
        )
    return (
        f"the drive runs the real clock (SYST:CLOC? {drive_clock}) but this run expects "
        "the virtual clock: SYST:STEP would be refused; "
        f"{advice or 'drop ' + flag + ', or serve the drive with --clock virtual'}"
    )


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
    resync_timeout : float, optional
        Seconds to wait for the marker's reply when resynchronising (default five
        reply timeouts, at least 1 s).

    Notes
    -----
    The drive replies one response message per line that contains a query that
    succeeded (IEEE 488.2 section 8.4): the units joined by ``;``. :meth:`query`
    returns that message, :meth:`query_units` its units.

    A query that errors sends no reply, so a checked query sends the query and
    ``SYST:ERR?`` back to back: if the first line back has the error-reply form
    ``<int>,"<text>"`` the query produced nothing and that line is the error. A line
    that itself asks the error queue is followed by ``SYST:ERR?;:SYST:ECHO? <marker>``
    instead, whose reply no reply of the line can look like. A stale error queued by
    an earlier unchecked command surfaces at the next checked call, since the queue
    pops oldest first.

    After a timeout, a reply that cannot be matched, bytes that arrived while no reply
    was owed, or any interruption while a reply is owed, the client is out of step
    with the reply stream: it drops what
    has arrived, sends ``:SYST:ECHO? <marker>`` with a fresh marker and discards
    every line up to the marker's reply (:meth:`resync`). Until that succeeds it
    returns nothing: every call first tries again and raises :class:`DriveTimeout`
    if the marker does not come back.
    """

    def __init__(
        self,
        port: str,
        *,
        timeout: float = 2.0,
        baudrate: int = 115200,
        check: bool = True,
        resync_timeout: float | None = None,
    ) -> None:
        try:
            link = serial.serial_for_url(
                port, baudrate=baudrate, timeout=timeout, write_timeout=timeout
            )
        except (serial.SerialException, ValueError, OSError) as exc:
            raise DriveConnectionError(f"cannot open serial port {port}: {exc}") from exc
        self._attach(link, check, resync_timeout)

    @classmethod
    def over(
        cls, link: serial.SerialBase, *, check: bool = True, resync_timeout: float | None = None
    ) -> DriveClient:
        """A client over an already open pyserial port (its timeout is used)."""
        client = cls.__new__(cls)
        client._attach(link, check, resync_timeout)
        return client

    def _attach(self, link: serial.SerialBase, check: bool, resync_timeout: float | None) -> None:
        self._serial = link
        self.check = check
        if resync_timeout is None:
            resync_timeout = max(1.0, 5.0 * (link.timeout or 0.0))
        self.resync_timeout = resync_timeout
        #: whether every reply owed so far has been read (False: resync before anything)
        self._in_step = True
        self._markers = itertools.count(random.randrange(_MARKER_FLOOR, _MARKER_CEILING // 2))
        self._lines = LineReader(link)
        self._lines.discard()  # stale replies from an earlier session

    # -- lifecycle ------------------------------------------------------------------

    @property
    def serial(self) -> serial.SerialBase:
        """The underlying pyserial port."""
        return self._serial

    @property
    def lines(self) -> LineReader:
        """The reader of the reply stream: the bytes it holds belong to the port."""
        return self._lines

    @property
    def timeout(self) -> float | None:
        """Seconds to wait for a reply line."""
        return self._serial.timeout

    @property
    def in_step(self) -> bool:
        """False while the client owes a resynchronisation (after a timeout, say)."""
        return self._in_step

    def close(self) -> None:
        """Close the serial port; idempotent."""
        self._serial.close()

    def __enter__(self) -> DriveClient:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- raw lines ------------------------------------------------------------------

    def _send(self, *lines: str) -> None:
        payload = "".join(f"{line}\n" for line in lines)
        try:
            data = payload.encode("ascii")
        except UnicodeEncodeError as exc:
            raise UsageError(f"commands are ASCII only: {lines!r}") from exc
        try:
            write_port(self._serial, data)
            self._serial.flush()
        except serial.SerialTimeoutException as exc:
            raise DriveTimeout(f"could not send {lines!r} within {self.timeout} s") from exc
        except (serial.SerialException, OSError) as exc:
            raise DriveConnectionError(f"writing to the port failed: {exc}") from exc

    def _readline(self, waiting_for: str) -> str:
        raw = self._lines.readline(self.timeout)
        if raw is None:
            partial = self._lines.buffered
            got = f" (got {partial!r} so far)" if partial else ""
            raise DriveTimeout(f"no reply to {waiting_for!r} within {self.timeout} s{got}")
        return raw.decode("ascii", errors="replace").rstrip("\r\n")

    def _error_reply(self, line: str, waiting_for: str) -> tuple[int, str]:
        parsed = parse_error_reply(line)
        if parsed is None:
            raise DriveProtocolError(
                f"expected an error-queue reply after {waiting_for!r}, got {line!r}"
            )
        return parsed

    def _raise_for(self, first: tuple[int, str]) -> None:
        if first[0] == 0:
            return
        code, text = first
        raise DriveError(code, text, self.drain_errors())

    def _checks(self, check: bool | None) -> bool:
        return self.check if check is None else check

    # -- staying in step with the reply stream --------------------------------------

    def resync(self) -> None:
        """Find the client's place in the reply stream again.

        Drops what has arrived, sends ``:SYST:ECHO? <marker>`` with a marker never
        used before and discards every line until the marker comes back, so every
        reply still owed to an earlier line is gone.

        Raises
        ------
        DriveTimeout
            The marker did not come back within ``resync_timeout`` seconds (the drive
            is busy or gone); the client stays out of step and tries again at its
            next call.
        """
        self._in_step = False
        self._lines.discard()
        marker = str(next(self._markers))
        self._send(f"{ECHO_QUERY} {marker}")
        deadline = time.monotonic() + self.resync_timeout
        expected = marker.encode("ascii")
        while True:
            line = self._lines.readline(max(0.0, deadline - time.monotonic()))
            if line is None:
                break
            if line.strip() == expected:
                self._in_step = True
                return
            # otherwise a reply owed to an earlier line: dropped
        raise DriveTimeout(
            f"could not resynchronise with the drive: the marker {marker} "
            f"did not come back within {self.resync_timeout} s"
        )

    def _unread(self) -> bool:
        """Bytes have arrived that no call asked for, held by the line buffer or waiting
        in the port (a port without the count: held ones only)."""
        return self._lines.has_unread()

    @contextlib.contextmanager
    def _owed(self, *, reads: bool = True) -> Iterator[None]:
        """Around one command and the replies it is owed: in step before and after.

        A timeout or a reply that cannot be matched leaves the client out of step; it
        tries to resynchronise at once (and again at the next call if that fails),
        then raises the original error. Any other interruption (Ctrl-C, a broken
        port) leaves it out of step for the next call to repair. A call that ``reads``
        replies first resynchronises if bytes are waiting that no call asked for.
        """
        if not self._in_step or (reads and self._unread()):
            # a line waiting before anything was sent belongs to no call of ours
            self.resync()
        self._in_step = False
        try:
            yield
        except (DriveTimeout, DriveProtocolError):
            with contextlib.suppress(DriveTimeout, DriveConnectionError):
                self.resync()
            raise
        self._in_step = True

    def _transact(self, command: str, check: bool) -> tuple[str | None, tuple[int, str]]:
        """Send ``command``; return its response message (None: none) and, if ``check``,
        the error-queue sentinel's answer (``(0, "No error")`` unchecked)."""
        with self._owed():
            if not check:
                self._send(command)
                message, sentinel = self._readline(command), (0, "No error")
            elif _may_reply_like_the_error_queue(command):
                message, sentinel = self._transact_marked(command)
            else:
                self._send(command, ERROR_QUERY)
                first = self._readline(command)
                if parse_error_reply(first) is not None:
                    return None, self._error_reply(first, command)
                message, sentinel = first, self._error_reply(self._readline(ERROR_QUERY), command)
            _checked_units(command, message)
            return message, sentinel

    def _transact_marked(self, command: str) -> tuple[str | None, tuple[int, str]]:
        """A checked line whose replies may look like the error queue's: the sentinel
        carries a marker, ``SYST:ERR?;:SYST:ECHO? <marker>``."""
        marker = str(next(self._markers))
        self._send(command, f"{ERROR_QUERY};{ECHO_QUERY} {marker}")
        lines: list[str] = []
        while True:
            line = self._readline(command)
            head, sep, tail = line.rpartition(";")
            if sep and tail == marker and parse_error_reply(head) is not None:
                break
            lines.append(line)
        if len(lines) > 1:
            raise DriveProtocolError(
                f"{command!r} was answered by {len(lines)} lines, "
                f"one response message expected: {lines!r}"
            )
        return (lines[0] if lines else None), self._error_reply(head, ERROR_QUERY)

    def _query_with_error_unit(self, line: str) -> str:
        """A checked line of queries with the sentinel as its last command,
        ``line;:SYST:ERR?``: one message back, whose last unit is the sentinel's
        whatever the units before it look like (``line`` must run whole)."""
        with self._owed():
            self._send(f"{line};:{ERROR_QUERY}")
            message = self._readline(line)
            units = _checked_units(line, message, sentinel=True)
            sentinel = self._error_reply(units[-1] if units else "", line)
        self._raise_for(sentinel)
        if len(units) < 2:
            raise DriveProtocolError(f"{line!r} sent no reply yet queued no error")
        return message[: len(message) - len(units[-1]) - 1]

    # -- commands -------------------------------------------------------------------

    def write(self, command: str, *, check: bool | None = None) -> None:
        """Send a set command (no reply expected).

        With ``check`` (the client's default unless given), ``SYST:ERR?`` follows and
        a non-zero answer raises :class:`DriveError`. A line containing a query is
        refused (its reply would be left unread): use :meth:`query` or :meth:`exchange`.
        """
        if _query_headers(command):
            raise UsageError(f"{command!r} contains a query; use query() or exchange()")
        if not self._checks(check):
            with self._owed(reads=False):
                self._send(command)
            return
        with self._owed():
            self._send(command, ERROR_QUERY)
            sentinel = self._error_reply(self._readline(ERROR_QUERY), command)
        self._raise_for(sentinel)

    def query(self, command: str, *, check: bool | None = None) -> str:
        """Send a line with one or more queries; return its response message (no LF).

        A line with several queries (``MEAS:SPE?;TORQ?``) is answered by one message,
        its units joined by ``;`` (:meth:`query_units` splits them).

        Raises
        ------
        DriveError
            With ``check``: a query errored (it replied nothing) or an earlier
            error was still queued.
        DriveTimeout
            No complete reply line within the timeout (the client resynchronises).
        """
        check = self._checks(check)
        message, sentinel = self._transact(command, check)
        if sentinel[0] != 0:
            raise DriveError(sentinel[0], sentinel[1], self.drain_errors())
        if message is None:
            raise DriveProtocolError(f"{command!r} sent no reply yet queued no error")
        return message

    def query_units(self, command: str, *, check: bool | None = None) -> list[str]:
        """The response units of a line of queries, one per query, in order.

        With ``check`` a query that errored raises :class:`DriveError`, so the list
        has one unit per query of the line.
        """
        return split_units(self.query(command, check=check))

    def query_floats(self, command: str, *, check: bool | None = None) -> list[float]:
        """The units of a line of numeric queries as numbers (``MEAS:SPE?;TORQ?``)."""
        return [parse_float(unit) for unit in self.query_units(command, check=check)]

    def next_error(self) -> tuple[int, str]:
        """Pop the oldest error: ``(0, "No error")`` when the queue is empty."""
        with self._owed():
            self._send(ERROR_QUERY)
            return self._error_reply(self._readline(ERROR_QUERY), ERROR_QUERY)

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

        The line is followed by ``SYST:ERR?;:SYST:ECHO? <marker>``; what arrives before
        that sentinel's reply is the line's response message. Remaining errors are
        drained.
        """
        with self._owed():
            message, sentinel = self._transact_marked(line)
        result = Exchange(
            queries=len(_query_headers(line)), message=message, replies=split_units(message or "")
        )
        if sentinel[0] != 0:
            result.errors = [sentinel, *self.drain_errors()]
        return result

    def clock(self) -> str:
        """``SYST:CLOC?``: how the drive's simulated time advances, ``REAL`` or ``VIRT``."""
        kind = self.query("SYST:CLOC?").strip().upper()
        if kind not in (CLOCK_REAL, CLOCK_VIRTUAL):
            raise DriveProtocolError(f"expected REAL or VIRT from SYST:CLOC?, got {kind!r}")
        return kind

    def require_clock(
        self, *, virtual: bool, flag: str = "--virtual", advice: str | None = None
    ) -> None:
        """Refuse a run whose clock is not the drive's (see :func:`clock_mismatch`).

        Raises
        ------
        UsageError
            With a sentence that names both clocks and the flag to use.
        """
        refusal = clock_mismatch(self.clock(), virtual, flag, advice)
        if refusal is not None:
            raise UsageError(refusal)

    def self_test(self) -> int:
        """``*TST?``: 0 when the firmware's self-test passes, else its failure bits."""
        return parse_int(self.query("*TST?"))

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
        """``SYST:STEP``: advance virtual time by ``seconds`` (0 < s ≤ 60; virtual clock).

        Raises
        ------
        ClockMismatchError
            The drive refused the step (-221) because it runs the real clock; the
            message names both clocks and the server option to use.
        """
        try:
            self.write(f"SYST:STEP {_number(seconds)}")
        except DriveError as exc:
            refusal = self._clock_refusal(exc)
            if refusal is None:
                raise
            raise refusal from exc

    def step_and_query(
        self, seconds: float, query: str, *, first: str | None = None, check: bool | None = None
    ) -> str:
        """One line that sets, steps and queries: ``first;:SYST:STEP s;:query``.

        What :meth:`write` of ``first``, :meth:`step` and :meth:`query` do one after
        the other, in one line and one response message: the queries see the state
        ``seconds`` later, with the settings of ``first`` applied before the step.

        Parameters
        ----------
        seconds : float
            Virtual time to advance, s (0 < s ≤ 60).
        query : str
            One or more queries from the root (``MEAS:SPE?;TORQ?``).
        first : str, optional
            Set commands to run before the step (``FREQ 47500.0``); no queries.
        check : bool, optional
            As for :meth:`query` (the client's default unless given).

        Returns
        -------
        str
            The response message of the line's queries (units joined by ``;``).

        Raises
        ------
        ClockMismatchError
            The drive refused the step (-221) because it runs the real clock.
        DriveError
            With ``check``: a command of the line errored (its queries' units are not
            returned) or an earlier error was still queued.
        """
        if first is not None and _query_headers(first):
            raise UsageError(f"{first!r} contains a query; the queries go in query")
        if not _query_headers(query):
            raise UsageError(f"{query!r} contains no query")
        head = "" if first is None else f"{first.rstrip().rstrip(';')};:"
        queries = query.strip().lstrip(":").rstrip(";")
        root = "" if queries.startswith("*") else ":"  # a common command takes no colon
        line = f"{head}SYST:STEP {_number(seconds)};{root}{queries}"
        one_line = f"{line};:{ERROR_QUERY}"
        try:
            if self._checks(check) and _runs_whole(one_line):
                return self._query_with_error_unit(line)
            # unchecked, or a line the sentinel cannot join: the sentinel on a line of its own
            return self.query(line, check=check)
        except DriveError as exc:
            refusal = self._clock_refusal(exc)
            if refusal is None:
                raise
            raise refusal from exc

    def _clock_refusal(self, exc: DriveError) -> ClockMismatchError | None:
        """The error for a step the drive refused (-221) because it runs the real
        clock; None for any other error."""
        if exc.code != -221 or self.clock() != CLOCK_REAL:
            return None
        sentence = clock_mismatch(
            CLOCK_REAL, True, advice="serve the drive with --clock virtual to step its time"
        )
        return ClockMismatchError(str(sentence), exc.queued)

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
        self.write(frequency_command(hz))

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
