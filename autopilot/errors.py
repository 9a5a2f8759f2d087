"""The autopilot's own exception tree.

Each error is also the matching built-in so callers may catch either. Errors that wrap another
are raised ``from`` it.
"""


class AutopilotError(Exception):
    """Base of every error the autopilot raises on purpose."""


class ConfigError(AutopilotError, ValueError):
    """A configuration file or value is invalid. The message names the key and the file."""

    def __init__(self, message: str, *, key: str | None = None, file: str | None = None):
        where = ""
        if key:
            where += f"{key}: "
        if file:
            where = f"{file}: {where}"
        super().__init__(f"{where}{message}")
        self.key = key
        self.file = file
        self.reason = message


class GainError(ConfigError):
    """A controller gain set is invalid: non-positive, non-Hurwitz, or unstable when sampled."""


class AllocationError(AutopilotError, ValueError):
    """The thruster configuration matrix cannot be inverted (B W⁻¹ Bᵀ singular)."""
