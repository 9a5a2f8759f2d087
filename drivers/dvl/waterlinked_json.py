"""Water Linked DVL-A50/A125 JSON protocol over TCP (port 16171, ``json_v3.x``).

One JSON object per line. The DVL ends each line with CR LF (Water Linked's own TCP parser,
``waterlinked/dvl-python`` ``tcp/dvl_tcp_parser.py``, splits the stream on ``"\\r\\n"``); the
parser accepts LF, CR LF or CR. Objects are told apart by their ``type`` only:

* ``"velocity"``: ``vx, vy, vz`` (m/s), ``velocity_valid``, ``altitude`` (m, -1 without lock),
  ``fom`` (m/s), ``status`` → :class:`~drivers.samples.VelocitySample`.
* ``"position_local"``: ``x, y, z`` (m, z down), ``std`` (m), ``roll, pitch, yaw`` (deg),
  ``status`` (0 ok) → :class:`~drivers.samples.PositionSample` (angles in rad).
* ``"response"``: a command reply (``response_to``, ``success``, ``error_message``, ``result``);
  kept in :attr:`WaterLinkedJsonParser.responses`, ``success: false`` counted in
  ``device_errors``.
* any other ``type`` counts as a good frame and is ignored; a line that is not a JSON object
  with a ``type`` (or misses a required field) is a bad frame.

The JSON stream has no checksum: reports are checked against physical plausibility limits
(:mod:`drivers.dvl.plausibility`; options ``max_speed``, ``max_altitude``, ``max_fom``,
``max_velocity_variance``, ``max_position``), and an implausible one is a bad frame, counted
by reason in ``parser.implausible``.

Commands are ``{"command": "reset_dead_reckoning" | "calibrate_gyro" | "trigger_ping" |
"get_config"}`` and ``{"command": "set_config", "parameters": {...}}``. Reference: Water Linked
``docs/dvl/dvl-protocol.md``. Axes as in :mod:`drivers.dvl.waterlinked_serial`.
"""

from __future__ import annotations

import json
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from drivers.base import LineParser, Sample, StreamDriver, TcpOptions
from drivers.clockmap import DeviceClock
from drivers.dvl.plausibility import DvlLimits, Plausibility, PlausibilityOptions
from drivers.samples import PositionSample, VelocitySample

__all__ = [
    "WaterLinkedJsonDvl",
    "WaterLinkedJsonOptions",
    "WaterLinkedJsonParser",
    "encode_command_json",
]

FORMAT = "json_v3.1"
_DECODER = json.JSONDecoder()


EOL = b"\r\n"
"""Line end of the DVL's reports and responses (see the module docstring)."""


def _dump(obj: Mapping[str, Any], eol: bytes = EOL) -> bytes:
    return json.dumps(obj, separators=(",", ":")).encode("utf-8") + eol


def encode_command_json(command: str, parameters: Mapping[str, Any] | None = None) -> bytes:
    """A command line, e.g. ``{"command":"reset_dead_reckoning"}`` + LF (the DVL reads a line)."""
    obj: dict[str, Any] = {"command": command}
    if parameters is not None:
        obj["parameters"] = dict(parameters)
    return _dump(obj, b"\n")


def _num(obj: Mapping[str, Any], key: str, default: float | None = None) -> float:
    v = obj.get(key, default)
    if v is None or isinstance(v, bool) or not isinstance(v, int | float):
        raise ValueError(f"{key}: not a number")
    return float(v)


def _covariance(obj: Mapping[str, Any]) -> list[float] | None:
    """The 3×3 ``covariance`` as 9 row-major floats, None when absent."""
    rows = obj.get("covariance")
    if rows is None:
        return None
    if not isinstance(rows, list) or len(rows) != 3 or not all(isinstance(r, list) and len(r) == 3 for r in rows):
        raise ValueError("covariance: not 3×3")
    out = [v for r in rows for v in r]
    if any(isinstance(v, bool) or not isinstance(v, int | float) for v in out):
        raise ValueError("covariance: not numbers")
    return [float(v) for v in out]


def _status(obj: Mapping[str, Any]) -> int:
    v = obj.get("status", 0)
    if isinstance(v, bool) or not isinstance(v, int):
        raise ValueError("status: not an integer")
    return v


class WaterLinkedJsonParser(LineParser):
    """Sans-IO parser of the Water Linked JSON stream.

    A line with a garbage prefix is searched for a ``{`` from which a whole JSON object decodes
    to the end of the line.

    Parameters
    ----------
    max_buffer : int
        Buffer bound and longest line, bytes.
    stats : ParserStats, optional
        Counters to update.
    limits : DvlLimits, optional
        Plausibility limits; None (the parser's default) checks none, the driver passes its
        options'.

    Attributes
    ----------
    responses : deque of dict
        The last ``type: response`` objects, newest last.
    implausible : Counter of str
        Reports rejected by the plausibility limits, by reason.
    """

    def __init__(self, max_buffer: int = 65536, stats=None, limits: DvlLimits | None = None) -> None:
        super().__init__(max_buffer, stats)
        self.max_line = max_buffer
        self.responses: deque[dict[str, Any]] = deque(maxlen=16)
        self.plausibility = Plausibility(limits)
        self.implausible = self.plausibility.rejected
        self.device_clock = DeviceClock()  # time_of_validity on our clock: a report read late says so

    def _parse_line(self, line: bytes, t: float) -> tuple[list[Sample], int] | None:
        text = line.decode("utf-8", errors="surrogateescape")
        start = text.find("{")
        while start >= 0:
            try:
                obj, end = _DECODER.raw_decode(text, start)
            except ValueError:
                obj, end = None, -1
            if isinstance(obj, dict) and not text[end:].strip():
                samples = self._decode(obj, t)
                if samples is not None:
                    return samples, len(text[:start].encode("utf-8", errors="surrogateescape"))
            start = text.find("{", start + 1)
        return None

    def _decode(self, obj: dict[str, Any], t: float) -> list[Sample] | None:
        kind = obj.get("type")
        if not isinstance(kind, str):
            return None
        try:
            if kind == "velocity":
                return [self._velocity(obj, t)]
            if kind == "position_local":
                return [self._position(obj, t)]
        except ValueError:
            return None
        if kind == "response":
            self.responses.append(obj)
            if obj.get("success") is not True:
                self.stats.device_errors += 1
        return []

    def _velocity(self, obj: dict[str, Any], t: float) -> VelocitySample:
        valid = obj.get("velocity_valid")
        if not isinstance(valid, bool):
            raise ValueError("velocity_valid: not a bool")
        vx, vy, vz = _num(obj, "vx"), _num(obj, "vy"), _num(obj, "vz")
        altitude = _num(obj, "altitude", math.nan)
        if altitude < 0 and not valid:
            altitude = math.nan  # -1: no lock
        fom = _num(obj, "fom", math.nan)
        if not self.plausibility.velocity_ok(vx, vy, vz, valid, altitude, fom, _covariance(obj)):
            raise ValueError("velocity: implausible")
        lat = self.device_clock.of_report(obj.get("time_of_validity"), obj.get("time_of_transmission"), t)
        return VelocitySample(
            t=t, vx=vx, vy=vy, vz=vz, valid=valid, altitude=altitude, fom=fom, status=_status(obj), latency=lat
        )

    def _position(self, obj: dict[str, Any], t: float) -> PositionSample:
        status = _status(obj)
        x, y, z, std = _num(obj, "x"), _num(obj, "y"), _num(obj, "z"), _num(obj, "std", math.nan)
        yaw, roll, pitch = (math.radians(_num(obj, k, math.nan)) for k in ("yaw", "roll", "pitch"))
        if not self.plausibility.position_ok(x, y, z, std, (roll, pitch, yaw)):
            raise ValueError("position: implausible")
        return PositionSample(
            t=t, x=x, y=y, z=z, valid=status == 0, std=std, yaw=yaw, roll=roll, pitch=pitch, status=status
        )


@dataclass(frozen=True, slots=True)
class WaterLinkedJsonOptions(PlausibilityOptions, TcpOptions):
    """Options of :class:`WaterLinkedJsonDvl` (see :class:`~drivers.base.TcpOptions`).

    Attributes
    ----------
    host : str
        DVL address (factory default 192.168.194.95).
    port : int
        JSON port, 16171.
    max_buffer : int
        Parser buffer bound and longest accepted line, bytes.
    max_speed, max_altitude, max_fom, max_velocity_variance, max_position : float
        Plausibility limits (m/s, m, m/s, (m/s)², m); see
        :class:`~drivers.dvl.plausibility.PlausibilityOptions`.
    """

    host: str = "192.168.194.95"
    port: int = 16171
    max_buffer: int = 65536

    def __post_init__(self) -> None:
        TcpOptions.__post_init__(self)
        PlausibilityOptions.__post_init__(self)  # DriverConfigError naming a bad limit


class WaterLinkedJsonDvl(StreamDriver):
    """Water Linked DVL over its TCP JSON port; main samples :class:`VelocitySample`, also
    :class:`PositionSample` (``latest(PositionSample)``)."""

    kind = "dvl"
    Options = WaterLinkedJsonOptions
    sample_type = VelocitySample
    options: WaterLinkedJsonOptions
    parser: WaterLinkedJsonParser

    def _make_parser(self) -> WaterLinkedJsonParser:
        return WaterLinkedJsonParser(self.options.max_buffer, self.stats, DvlLimits.of(self.options))

    async def command(
        self, command: str, parameters: Mapping[str, Any] | None = None, timeout: float = 1.0
    ) -> dict[str, Any]:
        """Send a JSON command and return the DVL's ``type: response`` object for it.

        Raises
        ------
        DriverTimeoutError
            No response within ``timeout`` (s).
        TransportError
            Not connected.
        """
        return await self._request(
            encode_command_json(command, parameters), lambda r: r.get("response_to") == command, timeout
        )

    async def reset_dead_reckoning(self, timeout: float = 1.0) -> bool:
        """Send ``reset_dead_reckoning``; True when the DVL reports success."""
        return (await self.command("reset_dead_reckoning", timeout=timeout)).get("success") is True
