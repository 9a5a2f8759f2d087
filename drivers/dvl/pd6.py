"""Teledyne RDI PD6 (ASCII) DVL output, as sent by Teledyne units and by Water Linked DVLs
(serial output mode ``wcp,2`` or TCP port 1037).

Lines end with CR LF and carry no checksum::

    :SA,±PP.PP,±RR.RR,HHH.HH                   pitch, roll, heading, deg
    :TS,YYMMDDHHmmsshh,SS.S,+TT.T,DDDD.D,CCCC.C,BBB
    :BI,±XXXXX,±YYYYY,±ZZZZZ,±EEEEE,S          instrument frame + error velocity, mm/s
    :BS,±TTTTT,±LLLLL,±NNNNN,S                 ship frame, mm/s
    :BE,±EEEEE,±NNNNN,±UUUUU,S                 earth frame, mm/s
    :BD,±EEEEEEEE.EE,±NNNNNNNN.NN,±UUUUUUUU.UU,DDDD.DD,TTT.TT
                                               distance made good E/N/U, range to bottom, m;
                                               time since the last good velocity, s

``S`` is ``A`` (good) or ``V`` (bad); -32768 marks a bad component. ``:W?`` are the water-mass
equivalents (counted, not used). Velocity fields are read as decimal numbers: Water Linked
documents ``:BS`` as ``±TTTTTTTT.TT`` mm/s, so a fraction may follow the integer part.

Who made the unit matters (``vendor``): Water Linked's PD6 differs from Teledyne's in three
ways (Water Linked ``docs/dvl/dvl-protocol.md``, "PD6 protocol (TCP/Serial)"):

* its ``:BI`` is in the vehicle frame (x forward, y starboard, z down), not Teledyne's
  instrument frame;
* its ``:BS`` N and ``:BI`` Z are the z-axis velocity, positive down (the documented example
  sends ``N = +2000`` and ``Z = +2000`` for the ``wrz`` vz = +2.000);
* its ``:BD`` distances and time since the last good velocity are "always 0": only the range to
  bottom is real, so a Water Linked ``:BD`` yields no position (a "valid" (0, 0) would pin the
  position estimate at the origin; use the JSON or serial dead reckoning for position).

There is no reliable way to tell the two apart on the wire (a Teledyne unit also sends zero
distances until it moves), so ``vendor`` is an option, ``"teledyne"`` by default.

PD6 has no checksum: reports are checked against physical plausibility limits
(:mod:`drivers.dvl.plausibility`; options ``max_speed``, ``max_altitude``, ``max_fom`` (the
``:BI`` error velocity), ``max_position`` (the ``:BD`` distances); ``max_velocity_variance``
is unused, PD6 has no covariance). An implausible line is a bad frame, counted by reason in
``parser.implausible``.

Axis conventions (what the parser converts to the body frame x forward, y starboard, z down):

* ship frame (``frame="ship"``, the default): T +port→starboard, L +aft→forward, N vertical, so
  vx = L, vy = T;
* instrument frame (``frame="instrument"``): Teledyne's (beam 3 forward, X starboard, Y forward,
  Z towards the transducer head, i.e. up for a down-looking unit): vx = Y, vy = X; Water
  Linked's (the vehicle frame): vx = X, vy = Y. The error velocity's magnitude goes to ``fom``.
* ``vertical`` is the sign of N / Z on the wire: ``"up"`` (Teledyne: N away from the bottom,
  vz = -N) or ``"down"`` (Water Linked: vz = +N); by default the vendor's.

A velocity sample is emitted as soon as its line arrives (no added latency); its ``altitude`` is
the range to bottom from the most recent ``:BD`` line (nan before the first one, or when the
range is 0). On a Teledyne unit each ``:BD`` line also yields a
:class:`~drivers.samples.PositionSample` with the distance made good as x = north, y = east,
z = -up (m), valid when the time since the last good velocity is below ``max_bd_age``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from drivers.base import LineParser, Sample, SerialOptions, StreamDriver
from drivers.dvl.plausibility import DvlLimits, Plausibility, PlausibilityOptions
from drivers.errors import DriverConfigError
from drivers.samples import PositionSample, VelocitySample

__all__ = ["BAD", "VENDORS", "Pd6Dvl", "Pd6Options", "Pd6Parser", "Vendor"]

BAD = -32768
"""PD6 marker of an invalid velocity component."""

Vendor = Literal["teledyne", "waterlinked"]
VENDORS: tuple[str, ...] = ("teledyne", "waterlinked")
_VERTICAL: dict[str, Literal["up", "down"]] = {"teledyne": "up", "waterlinked": "down"}  # the vendor's sign of N / Z


def _floats(fields: list[str]) -> bool:
    for f in fields:
        float(f)  # raises ValueError
    return True


def _velocities(fields: list[str]) -> bool:
    _floats(fields[:-1])
    return fields[-1].strip() in ("A", "V")


def _ts(fields: list[str]) -> bool:
    return len(fields[0]) == 14 and fields[0].isdigit() and _floats(fields[1:5]) and fields[5].strip() != ""


# sentences that are checked and counted but not used: id -> (field count, validator)
_OTHER = {
    b"SA": (3, _floats),
    b"TS": (6, _ts),
    b"BE": (4, _velocities),
    b"WI": (5, _velocities),
    b"WS": (4, _velocities),
    b"WE": (4, _velocities),
    b"WD": (5, _floats),
}


class Pd6Parser(LineParser):
    """Sans-IO PD6 parser.

    Parameters
    ----------
    frame : {"ship", "instrument"}
        Which velocity line to use (see the module docstring).
    vertical : {"up", "down"} or None
        Sign convention of N / Z on the wire; None: the vendor's.
    max_bd_age : float
        ``:BD`` positions are valid while the time since the last good velocity is below this, s.
    max_buffer : int
        Buffer bound, bytes.
    stats : ParserStats, optional
        Counters to update.
    vendor : {"teledyne", "waterlinked"}
        Maker of the unit (module docstring).
    limits : DvlLimits, optional
        Plausibility limits; None (the parser's default) checks none, the driver passes its
        options'.

    Attributes
    ----------
    implausible : Counter of str
        Lines rejected by the plausibility limits, by reason.
    """

    max_line = 256

    def __init__(
        self,
        frame: Literal["ship", "instrument"] = "ship",
        vertical: Literal["up", "down"] | None = None,
        max_bd_age: float = 5.0,
        max_buffer: int = 4096,
        stats=None,
        vendor: Vendor = "teledyne",
        limits: DvlLimits | None = None,
    ) -> None:
        super().__init__(max_buffer, stats)
        if vendor not in VENDORS:
            raise DriverConfigError(f"vendor must be one of {list(VENDORS)}, got {vendor!r}")
        vertical = vertical or _VERTICAL[vendor]
        if frame not in ("ship", "instrument") or vertical not in ("up", "down"):
            raise DriverConfigError("frame must be ship|instrument and vertical up|down")
        self.vendor = vendor
        self._want = b"BS" if frame == "ship" else b"BI"
        self._zsign = -1.0 if vertical == "up" else 1.0
        self._bi_vehicle = vendor == "waterlinked"  # :BI in the vehicle frame (X forward)
        self._bd_position = vendor == "teledyne"  # Water Linked's :BD distances are always 0
        self.max_bd_age = max_bd_age
        self._altitude = math.nan
        self.plausibility = Plausibility(limits)
        self.implausible = self.plausibility.rejected

    def _parse_line(self, line: bytes, t: float) -> tuple[list[Sample], int] | None:
        start = line.find(b":")
        while start >= 0:
            samples = self._decode(line[start:], t)
            if samples is not None:
                return samples, start
            start = line.find(b":", start + 1)
        return None

    def _decode(self, line: bytes, t: float) -> list[Sample] | None:
        if len(line) < 4 or line[3] != 0x2C:  # ','
            return None
        ident = line[1:3]
        try:
            fields = line[4:].decode("ascii").split(",")
            if ident == b"BD":
                return self._distance(fields, t)
            if ident in (b"BI", b"BS"):
                sample = self._velocity(ident, fields, t)
                return [sample] if ident == self._want else []
            spec = _OTHER.get(ident)
            if spec is None or len(fields) != spec[0] or not spec[1](fields):
                return None
            return []
        except (ValueError, UnicodeDecodeError):
            return None

    def _velocity(self, ident: bytes, f: list[str], t: float) -> VelocitySample:
        n = 4 if ident == b"BI" else 3
        if len(f) != n + 1 or f[n].strip() not in ("A", "V"):
            raise ValueError("bad velocity line")
        raw = [float(v) for v in f[:n]]  # mm/s; Water Linked's :BS may carry decimals
        if not all(map(math.isfinite, raw)):
            raise ValueError("non-finite velocity")
        ok = f[n].strip() == "A" and BAD not in raw[:3]
        a, b, c = (math.nan if v == BAD else v / 1000.0 for v in raw[:3])
        fom = math.nan
        if ident == b"BI" and raw[3] != BAD:
            fom = abs(raw[3]) / 1000.0
        if ident == b"BI" and self._bi_vehicle:
            a, b = b, a  # Water Linked's :BI is (X forward, Y starboard, Z)
        # now a = starboard, b = forward, c = vertical (BS: T, L, N; Teledyne BI: X, Y, Z)
        vz = self._zsign * c
        if not self.plausibility.velocity_ok(b, a, vz, ok, fom=fom):  # the altitude was checked on :BD
            raise ValueError("implausible velocity")
        return VelocitySample(t=t, vx=b, vy=a, vz=vz, valid=ok, altitude=self._altitude, fom=fom)

    def _distance(self, f: list[str], t: float) -> list[Sample]:
        if len(f) != 5:
            raise ValueError("bad :BD line")
        east, north, up, rng, age = (float(v) for v in f)
        altitude = rng if rng > 0 else math.nan
        if not self.plausibility.velocity_ok(0.0, 0.0, 0.0, True, altitude):  # only the range
            raise ValueError("implausible range")
        if self._bd_position and not self.plausibility.position_ok(north, east, -up):
            raise ValueError("implausible distance")
        self._altitude = altitude
        if not self._bd_position:
            return []  # the range is real, the distances are not
        return [PositionSample(t=t, x=north, y=east, z=0.0 - up, valid=age < self.max_bd_age)]


@dataclass(frozen=True, slots=True)
class Pd6Options(PlausibilityOptions, SerialOptions):
    """Options of :class:`Pd6Dvl` (see :class:`~drivers.base.SerialOptions`; for Water Linked's
    TCP port 1037 use ``url="socket://<dvl>:1037"``).

    Attributes
    ----------
    vendor : {"teledyne", "waterlinked"}
        Maker of the unit: set ``waterlinked`` for a Water Linked DVL (``wcp,2`` or TCP 1037);
        see the module docstring.
    frame : {"ship", "instrument"}
        Velocity line to use.
    vertical : {"up", "down"} or None
        Sign convention of N / Z on the wire; None (default): the vendor's.
    max_bd_age : float
        Validity limit of ``:BD`` positions, s (Teledyne only).
    max_speed, max_altitude, max_fom, max_velocity_variance, max_position : float
        Plausibility limits (m/s, m, m/s, (m/s)², m); see
        :class:`~drivers.dvl.plausibility.PlausibilityOptions`.
    """

    baudrate: int = 115200
    vendor: Vendor = "teledyne"
    frame: Literal["ship", "instrument"] = "ship"
    vertical: Literal["up", "down"] | None = None
    max_bd_age: float = 5.0

    def __post_init__(self) -> None:
        SerialOptions.__post_init__(self)
        PlausibilityOptions.__post_init__(self)  # DriverConfigError naming a bad limit


class Pd6Dvl(StreamDriver):
    """A DVL emitting PD6; main samples :class:`VelocitySample`, also :class:`PositionSample`."""

    kind = "dvl"
    Options = Pd6Options
    sample_type = VelocitySample
    options: Pd6Options

    def _make_parser(self) -> Pd6Parser:
        o = self.options
        return Pd6Parser(
            o.frame, o.vertical, o.max_bd_age, o.max_buffer, self.stats, vendor=o.vendor, limits=DvlLimits.of(o)
        )
