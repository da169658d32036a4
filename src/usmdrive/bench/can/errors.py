"""Errors of the bench's CAN node and its front ends."""

from __future__ import annotations

from usmdrive.errors import UsageError, UsmdriveError


class CanBenchError(UsmdriveError):
    """Base class of the CAN bench's errors."""


class CanFrameError(CanBenchError, ValueError):
    """A CAN frame that is not one of the bench's messages, or not well formed."""


class CanSpecError(CanBenchError, UsageError):
    """A ``--can`` front-end specification that is malformed or not available here."""
