"""The MAVLink 2 dialect we speak: pymavlink's ``development`` (common + AVAILABLE_MODES,
CURRENT_MODE, PARAM_ERROR), imported directly so no MAVLINK20 environment variable is needed."""

from pymavlink.dialects.v20 import development as mavlink

assert mavlink.WIRE_PROTOCOL_VERSION == "2.0"

__all__ = ["mavlink"]
