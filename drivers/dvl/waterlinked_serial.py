"""Water Linked DVL-A50/A125 serial protocol (2.x): ``wrz`` velocity and ``wrp`` position lines.

Frame: ``w`` + direction (``r`` from the DVL) + command char + ``,fields…`` + ``*xx`` + LF or
CR LF, where ``xx`` is the CRC-8 (poly 0x07, init 0, no reflection, xorout 0) of every byte
before ``*`` in lower-case hex. Reference: Water Linked ``docs/dvl/dvl-protocol.md``.

* ``wrz,vx,vy,vz,valid,altitude,fom,cov,tov,tot,time,status``: m/s, y/n, m, m/s, 9 values
  ``;``-separated (m/s)², Unix µs, Unix µs, ms, status bit 0 = high temperature →
  :class:`~drivers.samples.VelocitySample` (``status`` kept; a warning does not clear ``valid``).
* ``wrp,time_stamp,x,y,z,pos_std,roll,pitch,yaw,status``: s, m (z down), m, deg, 0 ok/1 error
  → :class:`~drivers.samples.PositionSample` (angles converted to rad, ``valid`` = status 0).
* ``wru`` (per-transducer) and the replies ``wra``/``wrv``/``wrw``/``wrc`` count as good frames
  and carry no sample; ``wrn`` (nak), ``wr?`` (malformed) and ``wr!`` (bad checksum) count as
  good frames and as ``device_errors``.

Reports are checked against physical plausibility limits (:mod:`drivers.dvl.plausibility`;
options ``max_speed``, ``max_altitude``, ``max_fom``, ``max_velocity_variance``,
``max_position``): the CRC-8 misses one random corruption in 256. An implausible report is a
bad frame, counted by reason in ``parser.implausible``.

The DVL's axes are its own body frame (x forward at the LED, y starboard, z down), or the
vehicle's when its ``mounting_rotation_offset`` is configured: set that on the DVL so that the
samples are in the vehicle body frame.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from drivers.base import LineParser, Sample, SerialOptions, StreamDriver
from drivers.clockmap import DeviceClock
from drivers.dvl.plausibility import DvlLimits, Plausibility, PlausibilityOptions
from drivers.samples import PositionSample, VelocitySample

__all__ = [
    "WaterLinkedSerialDvl",
    "WaterLinkedSerialOptions",
    "WaterLinkedSerialParser",
    "crc8",
    "encode_command",
]


def _crc8_table() -> list[int]:
    table = []
    for byte in range(256):
        c = byte
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return table


_CRC8 = _crc8_table()


def crc8(data: bytes) -> int:
    """CRC-8 (poly 0x07, init 0x00, no reflection, xorout 0x00; check("123456789") = 0xF4)."""
    c = 0
    for b in data:
        c = _CRC8[c ^ b]
    return c


def _frame(body: str) -> bytes:
    raw = body.encode("ascii")
    return raw + b"*%02x\r\n" % crc8(raw)


def encode_command(command: str) -> bytes:
    """A command line with its checksum, e.g. ``encode_command("wcr")`` → ``b"wcr*xx\\r\\n"``."""
    return _frame(command)


_REPLY_ERRORS = frozenset(b"n?!")


def _number(text: str) -> float:
    """A wrz time field (µs) as a float, nan when it is not a number (it is not checked otherwise)."""
    try:
        return float(text)
    except ValueError:
        return float("nan")


class WaterLinkedSerialParser(LineParser):
    """Sans-IO parser of the Water Linked serial output.

    A line may start with garbage (a cut frame, line noise): the parser tries every ``wr``
    in the line and keeps the first candidate whose CRC and fields are good.

    Parameters
    ----------
    max_buffer : int
        Buffer bound, bytes.
    stats : ParserStats, optional
        Counters to update.
    limits : DvlLimits, optional
        Plausibility limits; None (the parser's default) checks none, the driver passes its
        options'.

    Attributes
    ----------
    responses : deque of (str, list of str)
        The last command replies (``"a"``, ``"n"``, ``"v"``, …, with their fields), newest last.
    implausible : Counter of str
        Reports rejected by the plausibility limits, by reason.
    """

    max_line = 512

    def __init__(self, max_buffer: int = 4096, stats=None, limits: DvlLimits | None = None) -> None:
        super().__init__(max_buffer, stats)
        self.responses: deque[tuple[str, list[str]]] = deque(maxlen=16)
        self.plausibility = Plausibility(limits)
        self.implausible = self.plausibility.rejected
        self.device_clock = DeviceClock()  # time_of_validity on our clock: a report read late says so

    def _parse_line(self, line: bytes, t: float) -> tuple[list[Sample], int] | None:
        star = len(line) - 3
        if star < 3 or line[star] != 0x2A:  # '*'
            return None
        try:
            want = int(line[star + 1 :], 16)
        except ValueError:
            return None
        start = line.find(b"wr")
        while 0 <= start < star:
            if crc8(line[start:star]) == want:
                samples = self._decode(line[start:star], t)
                if samples is not None:
                    return samples, start
            start = line.find(b"wr", start + 1)
        return None

    def _decode(self, body: bytes, t: float) -> list[Sample] | None:
        try:
            text = body.decode("ascii")
        except UnicodeDecodeError:
            return None
        if len(text) < 3 or (len(text) > 3 and text[3] != ","):
            return None
        cmd = text[2]
        fields = text[4:].split(",") if len(text) > 3 else []
        try:
            if cmd == "z":
                return [self._velocity(fields, t)]
            if cmd == "p":
                return [self._position(fields, t)]
        except (ValueError, IndexError):
            return None
        if cmd == "u":
            return []
        self.responses.append((cmd, fields))
        if ord(cmd) in _REPLY_ERRORS:
            self.stats.device_errors += 1
        return []

    def _velocity(self, f: list[str], t: float) -> VelocitySample:
        if len(f) < 11 or f[3] not in ("y", "n") or len(f[6].split(";")) != 9:
            raise ValueError("wrz: bad fields")
        vx, vy, vz, altitude, fom = (float(f[i]) for i in (0, 1, 2, 4, 5))
        cov = [float(c) for c in f[6].split(";")]
        valid = f[3] == "y"
        if altitude < 0 and not valid:
            altitude = math.nan  # -1: no lock
        if not self.plausibility.velocity_ok(vx, vy, vz, valid, altitude, fom, cov):
            raise ValueError("wrz: implausible")
        return VelocitySample(
            t=t,
            vx=vx,
            vy=vy,
            vz=vz,
            valid=valid,
            altitude=altitude,
            fom=fom,
            status=int(f[10]),
            latency=self.device_clock.of_report(_number(f[7]), _number(f[8]), t),
        )

    def _position(self, f: list[str], t: float) -> PositionSample:
        if len(f) < 9:
            raise ValueError("wrp: bad fields")
        _, x, y, z, std, roll, pitch, yaw = (float(v) for v in f[:8])
        status = int(f[8])
        roll, pitch, yaw = (math.radians(a) for a in (roll, pitch, yaw))
        if not self.plausibility.position_ok(x, y, z, std, (roll, pitch, yaw)):
            raise ValueError("wrp: implausible")
        return PositionSample(
            t=t,
            x=x,
            y=y,
            z=z,
            valid=status == 0,
            std=std,
            yaw=yaw,
            roll=roll,
            pitch=pitch,
            status=status,
        )


@dataclass(frozen=True, slots=True)
class WaterLinkedSerialOptions(PlausibilityOptions, SerialOptions):
    """Options of :class:`WaterLinkedSerialDvl` (see :class:`~drivers.base.SerialOptions`).

    Attributes
    ----------
    baudrate : int
        Line speed, bit/s (the DVL's default 115200).
    max_speed, max_altitude, max_fom, max_velocity_variance, max_position : float
        Plausibility limits (m/s, m, m/s, (m/s)², m); see
        :class:`~drivers.dvl.plausibility.PlausibilityOptions`.
    """

    baudrate: int = 115200

    def __post_init__(self) -> None:
        SerialOptions.__post_init__(self)
        PlausibilityOptions.__post_init__(self)  # DriverConfigError naming a bad limit


class WaterLinkedSerialDvl(StreamDriver):
    """Water Linked DVL on its serial port; main samples :class:`VelocitySample`, also
    :class:`PositionSample` (``latest(PositionSample)``)."""

    kind = "dvl"
    Options = WaterLinkedSerialOptions
    sample_type = VelocitySample
    options: WaterLinkedSerialOptions
    parser: WaterLinkedSerialParser

    def _make_parser(self) -> WaterLinkedSerialParser:
        return WaterLinkedSerialParser(self.options.max_buffer, self.stats, DvlLimits.of(self.options))

    async def reset_dead_reckoning(self, timeout: float = 1.0) -> bool:
        """Send ``wcr``; True on ack (``wra``), False on nak (``wrn``).

        Raises
        ------
        DriverTimeoutError
            No ack or nak within ``timeout`` (s).
        TransportError
            Not connected.
        """
        cmd, _ = await self._request(encode_command("wcr"), lambda r: r[0] in ("a", "n"), timeout)
        return cmd == "a"
