"""The adapter side of SLCAN (the Lawicel CAN232/CANUSB ASCII protocol).

A host opens a serial port and speaks SLCAN to a CAN adapter; here the adapter is
emulated and its CAN side is the bench. :class:`SlcanAdapter` is the protocol as a
pure state machine over bytes (commands in, replies out; bus frames formatted for the
host); :class:`SlcanBus` is the emulator's end of the adapter as a python-can bus,
so :class:`~usmdrive.bench.can.node.CanBench` can talk to it like to any other.

Commands (each ends in CR; LF is ignored; replies CR for done, BEL for refused):

=========  ==================================================  ==================
command    meaning                                             reply
=========  ==================================================  ==================
(empty)    nothing                                             CR
``Sn``     bit rate, n = 0..8 (10 k .. 1 M), 9 = 83.3 k        CR; BEL if open
``sxxyy``  bit timing registers BTR0/BTR1 (recorded)           CR; BEL if open
``O``      open the channel                                    CR; BEL if open
``L``      open listen-only (the host may not send)            CR; BEL if open
``C``      close the channel                                   CR
``tiiil…`` send a standard frame (3 hex id, length, data)      ``z`` CR
``Tiiiiiiiil…``  send an extended frame (8 hex id)             ``Z`` CR
``riiil``  send a standard remote frame                        ``z`` CR
``Riiiiiiiil``  send an extended remote frame                  ``Z`` CR
``V``      hardware and software version                       ``Vhhss`` CR
``N``      serial number                                       ``Nxxxx`` CR
``F``      status flags, cleared by reading (open only)        ``Fxx`` CR
``Zn``     time stamps off (0) / on (1): ms of simulated time  CR; BEL if open
=========  ==================================================  ==================

Sending while closed or listen-only, malformed frames and any other command get
BEL. Frames from the bus reach the host only while the channel is open, as
``tiiildd…`` / ``Tiiiiiiiildd…`` (``riiil`` / ``Riiiiiiiil`` for remote frames),
followed by four hex digits of milliseconds (modulo 60000) when time stamps are on.
"""

from __future__ import annotations

import string
from collections import deque
from collections.abc import Callable
from typing import Any

import can

#: the reply to a command that was carried out
OK = b"\r"
#: the reply to a command that was refused
ERROR = b"\a"
#: the bytes that end what the adapter sends (a reply or a received frame)
REPLY_ENDS = OK + ERROR

#: ``Sn`` codes, bit/s (S9 as python-can's slcan interface uses it)
BITRATES: dict[str, int] = {
    "0": 10_000, "1": 20_000, "2": 50_000, "3": 100_000, "4": 125_000,
    "5": 250_000, "6": 500_000, "7": 750_000, "8": 1_000_000, "9": 83_300,
}
#: bit rate until the host sets one (``O`` with no ``S`` first still opens)
DEFAULT_BITRATE = 500_000
#: longest command kept (an extended frame with 8 data bytes is 26 characters); a
#: longer line is discarded and refused
MAX_COMMAND = 64
#: status flag: a frame from the bus was lost because the host did not read (``F``)
FLAG_DATA_OVERRUN = 0x08
#: the adapter's version reply, hardware then software, two decimal digits each
VERSION = "1001"
#: the adapter's serial number, four characters
SERIAL_NUMBER = "USM1"
#: time stamps count milliseconds modulo this, as Lawicel adapters do
TIMESTAMP_MODULUS_MS = 60_000

_HEX = frozenset(string.hexdigits)


def _hex(text: str) -> bool:
    return bool(text) and all(ch in _HEX for ch in text)


class SlcanAdapter:
    """An SLCAN adapter's protocol state.

    Parameters
    ----------
    clock : callable, optional
        Time for the ``Z1`` time stamps and for received frames, s (simulated time).
    on_open : callable, optional
        Called when the channel opens (to drop stale bytes a previous host left unread).

    Attributes
    ----------
    inbox : deque of can.Message
        Frames the host sent, oldest first, for the bus side to take.
    is_open, listen_only, timestamps : bool
        Channel state.
    bitrate : int
        Bit rate set by ``Sn``, bit/s (recorded only: the emulated bus is not paced).
    btr : str or None
        BTR0/BTR1 hex digits set by ``s``, if any.
    """

    def __init__(self, *, clock: Callable[[], float] | None = None,
                 on_open: Callable[[], None] | None = None) -> None:
        self._clock = clock
        self._on_open = on_open
        self.inbox: deque[can.Message] = deque()
        self.is_open = False
        self.listen_only = False
        self.timestamps = False
        self.bitrate = DEFAULT_BITRATE
        self.btr: str | None = None
        self._flags = 0
        self._line = bytearray()
        self._overlong = False

    # ------------------------------------------------------------- host side
    def feed(self, data: bytes) -> bytes:
        """Consume host bytes (any split); return the replies to send back."""
        replies = bytearray()
        for byte in data:
            if byte == 0x0D:
                if self._overlong:
                    replies += ERROR
                else:
                    replies += self.command(self._line.decode("ascii", errors="replace"))
                self._line.clear()
                self._overlong = False
            elif byte == 0x0A:
                continue  # tolerate CR LF line ends
            elif len(self._line) >= MAX_COMMAND:
                self._overlong = True
            else:
                self._line.append(byte)
        return bytes(replies)

    def discard_input(self) -> None:
        """Forget a partial command (its host hung up before its CR)."""
        self._line.clear()
        self._overlong = False

    def command(self, text: str) -> bytes:
        """Carry out one command (without its CR); returns the reply."""
        if not text:
            return OK
        head, rest = text[0], text[1:]
        if head in "tTrR":
            return self._transmit(head, rest)
        if head == "S":
            if self.is_open or rest not in BITRATES:
                return ERROR
            self.bitrate = BITRATES[rest]
            self.btr = None
            return OK
        if head == "s":
            if self.is_open or len(rest) != 4 or not _hex(rest):
                return ERROR
            self.btr = rest.upper()
            return OK
        if head in "OL" and not rest:
            if self.is_open:
                return ERROR
            self.is_open = True
            self.listen_only = head == "L"
            self._flags = 0
            if self._on_open is not None:
                self._on_open()
            return OK
        if head == "C" and not rest:
            self.is_open = False
            self.listen_only = False
            return OK
        if head == "V" and not rest:
            return f"V{VERSION}\r".encode()
        if head == "N" and not rest:
            return f"N{SERIAL_NUMBER}\r".encode()
        if head == "F" and not rest:
            if not self.is_open:
                return ERROR
            flags, self._flags = self._flags, 0
            return f"F{flags:02X}\r".encode()
        if head == "Z" and rest in ("0", "1"):
            if self.is_open:
                return ERROR
            self.timestamps = rest == "1"
            return OK
        return ERROR

    def _transmit(self, kind: str, rest: str) -> bytes:
        if not self.is_open or self.listen_only:
            return ERROR
        frame = self._parse_frame(kind, rest)
        if frame is None:
            return ERROR
        self.inbox.append(frame)
        return b"Z\r" if kind in "TR" else b"z\r"

    def _parse_frame(self, kind: str, rest: str) -> can.Message | None:
        extended = kind in "TR"
        remote = kind in "rR"
        width = 8 if extended else 3
        ident, length = rest[:width], rest[width:width + 1]
        payload = rest[width + 1:]
        if len(ident) != width or not _hex(ident) or not length or length not in "012345678":
            return None
        arbitration_id = int(ident, 16)
        if arbitration_id > (0x1FFFFFFF if extended else 0x7FF):
            return None
        dlc = int(length)
        if remote:
            if payload:
                return None
            data = b""
        else:
            if len(payload) != 2 * dlc or (payload and not _hex(payload)):
                return None
            data = bytes.fromhex(payload)
        return can.Message(timestamp=self._now(), arbitration_id=arbitration_id,
                           is_extended_id=extended, is_remote_frame=remote, dlc=dlc,
                           data=data, is_rx=True)

    # -------------------------------------------------------------- bus side
    def frame_text(self, frame: can.Message) -> bytes:
        """A bus frame as the host receives it; empty while the channel is closed.

        Error frames are not passed on; CAN FD frames are refused (the adapter is
        classic CAN).
        """
        if not self.is_open or frame.is_error_frame:
            return b""
        if frame.is_fd:
            raise can.CanOperationError("the SLCAN adapter carries classic CAN frames only")
        ident = (f"{frame.arbitration_id:08X}" if frame.is_extended_id
                 else f"{frame.arbitration_id:03X}")
        if frame.is_remote_frame:
            text = ("R" if frame.is_extended_id else "r") + ident + f"{frame.dlc:d}"
        else:
            text = (("T" if frame.is_extended_id else "t") + ident + f"{len(frame.data):d}"
                    + bytes(frame.data).hex().upper())
        if self.timestamps:
            ms = round(frame.timestamp * 1000.0) % TIMESTAMP_MODULUS_MS
            text += f"{ms:04X}"
        return (text + "\r").encode("ascii")

    def note_overrun(self) -> None:
        """A bus frame was lost on the way to the host (shows in ``F``)."""
        self._flags |= FLAG_DATA_OVERRUN

    def _now(self) -> float:
        return float(self._clock()) if self._clock is not None else 0.0


class SlcanBus(can.BusABC):
    """The emulator's end of an :class:`SlcanAdapter`, as a python-can bus.

    ``send`` passes a frame to the host (if the channel is open and the host keeps up);
    ``recv`` returns the frames the host sent, without waiting (the emulator is
    single-threaded: nothing can arrive during a wait).

    Parameters
    ----------
    adapter : SlcanAdapter
        The protocol state.
    sink : callable
        Writes bytes to the host (the pty server's ``send``).
    backlog : callable, optional
        Bytes already waiting for the host; with ``backlog_limit``, frames beyond it
        are dropped whole and flagged as a data overrun, as an adapter's FIFO would.
    backlog_limit : int
        Most bytes left waiting before frames are dropped.
    """

    def __init__(self, adapter: SlcanAdapter, sink: Callable[[bytes], None], *,
                 backlog: Callable[[], int] | None = None, backlog_limit: int = 1 << 17,
                 channel: str = "usmdrive-slcan", **kwargs: Any) -> None:
        self.adapter = adapter
        self._sink = sink
        self._backlog = backlog
        self._backlog_limit = backlog_limit
        self.channel_info = f"SLCAN adapter {channel}"
        #: bus frames dropped because the host did not read them in time
        self.dropped = 0
        super().__init__(channel, **kwargs)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        text = self.adapter.frame_text(msg)
        if not text:
            return  # channel closed: nobody on the host side hears the bus
        if self._backlog is not None and self._backlog() + len(text) > self._backlog_limit:
            self.dropped += 1
            self.adapter.note_overrun()
            return
        self._sink(text)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        inbox = self.adapter.inbox
        return (inbox.popleft() if inbox else None), False
