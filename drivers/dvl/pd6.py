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
equivalents (counted, not used).

Axis conventions (what the parser converts to the body frame x forward, y starboard, z down):

* ship frame (``frame="ship"``, the default): T +port→starboard, L +aft→forward, N +away from the
  bottom, so vx = L, vy = T, vz = -N;
* instrument frame (``frame="instrument"``): Teledyne's (beam 3 forward, X starboard, Y forward,
  Z towards the transducer head, i.e. up for a down-looking unit): vx = Y, vy = X, vz = -Z, and
  the error velocity's magnitude goes to ``fom``.
* ``vertical="down"`` flips the sign of N/Z for units that send it positive down (the Water
  Linked example in our notes shows ``N = +2000`` where its own ``wrz`` has vz = +2.000 down).

A velocity sample is emitted as soon as its line arrives (no added latency); its ``altitude`` is
the range to bottom from the most recent ``:BD`` line (nan before the first one, or when the
range is 0). Each ``:BD`` line also yields a :class:`~drivers.samples.PositionSample` with the
distance made good as x = north, y = east, z = -up (m), valid when the time since the last good
velocity is below ``max_bd_age``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from drivers.base import LineParser, Sample, SerialOptions, StreamDriver
from drivers.errors import DriverConfigError
from drivers.samples import PositionSample, VelocitySample

__all__ = ["Pd6Dvl", "Pd6Options", "Pd6Parser", "encode_pd6"]

BAD = -32768
"""PD6 marker of an invalid velocity component."""


def _floats(fields: list[str]) -> bool:
    for f in fields:
        float(f)  # raises ValueError
    return True


def _velocities(fields: list[str]) -> bool:
    for f in fields[:-1]:
        int(f)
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


def encode_pd6(
    vx: float,
    vy: float,
    vz: float,
    valid: bool = True,
    altitude: float = 1.0,
    distance: tuple[float, float, float] = (0.0, 0.0, 0.0),
    time_since_good: float = 0.0,
    error: float = 0.0,
) -> bytes:
    """Encode one PD6 bottom-track ensemble (``:BI``, ``:BS``, ``:BD`` lines, CR LF).

    Parameters
    ----------
    vx, vy, vz : float
        Body-frame velocity (x forward, y starboard, z down), m/s; sent in mm/s with the
        Teledyne axis conventions (N and Z up).
    valid : bool
        Sends ``A`` when true, else ``V`` with -32768 in every component.
    altitude : float
        Range to bottom, m.
    distance : (float, float, float)
        Distance made good east, north, up, m.
    time_since_good : float
        Time since the last good velocity, s.
    error : float
        Error velocity, m/s.
    """
    if valid:
        x, y, z, e = (round(v * 1000.0) for v in (vy, vx, -vz, error))
        flag = "A"
    else:
        x = y = z = e = BAD
        flag = "V"
    de, dn, du = distance
    return (
        f":BI,{x:+6d},{y:+6d},{z:+6d},{e:+6d},{flag}\r\n"
        f":BS,{x:+6d},{y:+6d},{z:+6d},{flag}\r\n"
        f":BD,{de:+12.2f},{dn:+12.2f},{du:+12.2f},{altitude:7.2f},{time_since_good:6.2f}\r\n"
    ).encode("ascii")


class Pd6Parser(LineParser):
    """Sans-IO PD6 parser.

    Parameters
    ----------
    frame : {"ship", "instrument"}
        Which velocity line to use (see the module docstring).
    vertical : {"up", "down"}
        Sign convention of N / Z on the wire.
    max_bd_age : float
        ``:BD`` positions are valid while the time since the last good velocity is below this, s.
    max_buffer : int
        Buffer bound, bytes.
    stats : ParserStats, optional
        Counters to update.
    """

    max_line = 256

    def __init__(
        self,
        frame: Literal["ship", "instrument"] = "ship",
        vertical: Literal["up", "down"] = "up",
        max_bd_age: float = 5.0,
        max_buffer: int = 4096,
        stats=None,
    ) -> None:
        super().__init__(max_buffer, stats)
        if frame not in ("ship", "instrument") or vertical not in ("up", "down"):
            raise DriverConfigError("frame must be ship|instrument and vertical up|down")
        self._want = b"BS" if frame == "ship" else b"BI"
        self._zsign = -1.0 if vertical == "up" else 1.0
        self.max_bd_age = max_bd_age
        self._altitude = math.nan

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
        raw = [int(v) for v in f[:n]]
        ok = f[n].strip() == "A" and BAD not in raw[:3]
        a, b, c = (math.nan if v == BAD else v / 1000.0 for v in raw[:3])
        fom = math.nan
        if ident == b"BI" and raw[3] != BAD:
            fom = abs(raw[3]) / 1000.0
        # BS: (T, L, N); BI: (X, Y, Z) — both: starboard, forward, vertical
        return VelocitySample(t=t, vx=b, vy=a, vz=self._zsign * c, valid=ok, altitude=self._altitude, fom=fom)

    def _distance(self, f: list[str], t: float) -> list[Sample]:
        if len(f) != 5:
            raise ValueError("bad :BD line")
        east, north, up, rng, age = (float(v) for v in f)
        self._altitude = rng if rng > 0 else math.nan
        return [PositionSample(t=t, x=north, y=east, z=0.0 - up, valid=age < self.max_bd_age)]


@dataclass(frozen=True, slots=True)
class Pd6Options(SerialOptions):
    """Options of :class:`Pd6Dvl` (see :class:`~drivers.base.SerialOptions`; for Water Linked's
    TCP port 1037 use ``url="socket://<dvl>:1037"``).

    Attributes
    ----------
    frame : {"ship", "instrument"}
        Velocity line to use.
    vertical : {"up", "down"}
        Sign convention of N / Z on the wire.
    max_bd_age : float
        Validity limit of ``:BD`` positions, s.
    """

    baudrate: int = 115200
    frame: Literal["ship", "instrument"] = "ship"
    vertical: Literal["up", "down"] = "up"
    max_bd_age: float = 5.0


class Pd6Dvl(StreamDriver):
    """A DVL emitting PD6; main samples :class:`VelocitySample`, also :class:`PositionSample`."""

    kind = "dvl"
    Options = Pd6Options
    sample_type = VelocitySample
    options: Pd6Options

    def _make_parser(self) -> Pd6Parser:
        o = self.options
        return Pd6Parser(o.frame, o.vertical, o.max_bd_age, o.max_buffer, self.stats)

