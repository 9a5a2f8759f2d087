"""The drivers' exception tree.

Each error is also the matching built-in, so callers may catch either (python-can's model:
``CanTimeoutError(CanError, TimeoutError)``).
"""


class DriverError(Exception):
    """Base of every error raised by a driver."""


class DriverConfigError(DriverError, ValueError):
    """A driver was given an option it does not know or a value out of range."""


class UnknownDriverError(DriverConfigError, LookupError):
    """No driver of that kind is registered under that name."""


class FrameError(DriverError, ValueError):
    """A frame failed its checksum, length or field checks (parsers count these, never raise them
    into the loop)."""


class TransportError(DriverError, OSError):
    """The serial port, socket or CAN bus failed."""


class DriverTimeoutError(TransportError, TimeoutError):
    """No data arrived within the configured time."""
