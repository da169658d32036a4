"""Errors a host sees when talking to the drive."""

from __future__ import annotations

from usmdrive.errors import UsmdriveError


class DriveError(UsmdriveError):
    """The drive reported an error on its SCPI error queue.

    Parameters
    ----------
    code : int
        SCPI error code (negative: standard; positive: device-specific).
    text : str
        The error's text as the drive sent it.
    queued : list of (int, str), optional
        Further errors that were waiting behind this one (the queue was drained).
    """

    def __init__(self, code: int, text: str, queued: list[tuple[int, str]] | None = None) -> None:
        self.code = code
        self.text = text
        self.queued = list(queued or [])
        more = f" (+{len(self.queued)} more queued)" if self.queued else ""
        super().__init__(f'{code},"{text}"{more}')


class ClockMismatchError(DriveError):
    """``SYST:STEP`` refused (-221) because the drive runs the real clock.

    Parameters
    ----------
    sentence : str
        What happened, naming both clocks and what to do (the exception's text).
    queued : list of (int, str), optional
        Further errors that were waiting behind the -221.
    """

    def __init__(self, sentence: str, queued: list[tuple[int, str]] | None = None) -> None:
        super().__init__(-221, "Settings conflict", queued)
        self.sentence = sentence

    def __str__(self) -> str:
        return self.sentence


# The name is the public API's (it reads as the condition, like TimeoutError).
class DriveTimeout(UsmdriveError, TimeoutError):  # noqa: N818
    """The drive did not send a complete reply line within the timeout."""


class DriveConnectionError(UsmdriveError, ConnectionError):
    """The serial port could not be opened or failed while in use."""


class DriveProtocolError(UsmdriveError):
    """A reply did not have the form the protocol promises (e.g. not a number)."""
