"""Errors of the MAVLink link (each also the matching built-in)."""

from autopilot.errors import AutopilotError


class MavlinkError(AutopilotError):
    """Base of the link's errors."""


class EndpointError(MavlinkError, OSError):
    """An endpoint cannot be opened (address in use, serial port missing …)."""


class SigningError(MavlinkError, ValueError):
    """The signing key file is missing, unreadable or not 32 bytes."""
