"""KVH DSP-1750/1760 fibre-optic gyro, 36-byte binary output.

Frame (multi-byte fields big-endian, as the KVH ICD and the ESA-PRL driver read them)::

    0  FE 81 FF 55        header (the BIT message starts FE 81 00 AA and is skipped)
    4  3 × f32 BE         gyro x, y, z: delta angle (default) or rate, rad or deg (=ROTUNITS)
    16 3 × f32 BE         accel x, y, z, g (zero on the FOG-only DSP-1760)
    28 u8                 status: bit 0/1/2 gyro X/Y/Z valid, bits 4-6 accel valid
    29 u8                 sequence 0..127, wraps
    30 i16 BE             temperature, °C (°C × 100 with =TEMPUNITS,C_100)
    32 u32 BE             CRC-32 (poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, xorout 0)
                          over bytes 0..31

Rate or delta-angle output is not visible in the frame (the status byte only carries validity
bits): it is a configuration of the unit (``=ROTFMT,RATE|DELTA``), so it is an option here, and
the driver can send the configuration itself (``configure=True``). In delta mode
``yaw_rate = delta_angle × rate_hz`` with the configured data rate (``=DR``). The unit takes
only the rates of :data:`DATA_RATES` (1, 5, 10, 25, 50, 100, 250, 500, 750 and 1000 Hz: the
KVH ICD's set, as ESA-PRL's ``drivers-dsp1760`` ``setDataRate`` encodes it); any other
``rate_hz`` is a configuration error, since a delta-mode unit sending at another rate than the
driver assumes scales every yaw rate wrongly. Sequence jumps are counted in
``stats.seq_gaps`` (one per jump).

The gyro axis about which the vehicle yaws is ``axis`` and ``sign`` maps it to the body z (down)
axis: with the unit's +z pointing up, use ``sign=-1``.
"""

from __future__ import annotations

import binascii
import math
import struct
from dataclasses import dataclass
from typing import Literal

from drivers.base import BufferedParser, Sample, SerialOptions, StreamDriver
from drivers.errors import DriverConfigError
from drivers.samples import GyroSample
from drivers.transport import Transport

__all__ = ["DATA_RATES", "HEADER", "KvhDsp1760", "KvhOptions", "KvhParser", "crc32_kvh"]

HEADER = b"\xfe\x81\xff\x55"
FRAME_LEN = 36
DATA_RATES = (1, 5, 10, 25, 50, 100, 250, 500, 750, 1000)
"""The data rates (Hz) ``=DR`` accepts; the unit refuses any other."""
FRAME_STRUCT = struct.Struct(">4s3f3fBBhI")  # header, gyro xyz, accel xyz, status, seq, temperature, CRC


_REVERSED_BITS = bytes(int(f"{b:08b}"[::-1], 2) for b in range(256))  # each byte's bits in reverse order


def crc32_kvh(data: bytes) -> int:
    """CRC-32/MPEG-2 (poly 0x04C11DB7, init 0xFFFFFFFF, no reflection, xorout 0;
    check("123456789") = 0x0376E6E7).

    Computed by zlib's reflected CRC-32 (the same polynomial, bits in reverse order): the bytes'
    bits reversed in, the register's bits reversed out and zlib's final xor undone, so each
    frame costs two C calls instead of a Python loop over its 32 bytes."""
    reflected = binascii.crc32(bytes(data).translate(_REVERSED_BITS)) ^ 0xFFFFFFFF
    return int.from_bytes(reflected.to_bytes(4, "little").translate(_REVERSED_BITS), "big")


class KvhParser(BufferedParser):
    """Sans-IO parser of the DSP-1750/1760 binary frames.

    Parameters
    ----------
    rotfmt : {"delta", "rate"}
        Gyro output format configured on the unit.
    rotunits : {"rad", "deg"}
        Gyro units configured on the unit.
    rate_hz : float
        Data rate configured on the unit (=DR), Hz; converts delta angles to rates (the
        options allow only :data:`DATA_RATES`).
    axis : {"x", "y", "z"}
        Gyro axis aligned with the vehicle's yaw axis.
    sign : float
        +1 or -1, maps that axis to the body z (down) axis.
    temp_c100 : bool
        Temperature field is °C × 100.
    max_buffer : int
        Buffer bound, bytes.
    stats : ParserStats, optional
        Counters to update.
    """

    def __init__(
        self,
        rotfmt: Literal["delta", "rate"] = "delta",
        rotunits: Literal["rad", "deg"] = "rad",
        rate_hz: float = 1000.0,
        axis: Literal["x", "y", "z"] = "z",
        sign: float = 1.0,
        temp_c100: bool = False,
        max_buffer: int = 4096,
        stats=None,
    ) -> None:
        super().__init__(max_buffer, stats)
        if rotfmt not in ("delta", "rate") or rotunits not in ("rad", "deg") or axis not in "xyz":
            raise DriverConfigError("bad rotfmt/rotunits/axis")
        if not rate_hz > 0 or sign not in (1.0, -1.0):
            raise DriverConfigError("rate_hz must be > 0 Hz and sign ±1")
        self.delta = rotfmt == "delta"
        self.scale = sign * (math.pi / 180.0 if rotunits == "deg" else 1.0)
        self.rate_hz = rate_hz
        self.axis = "xyz".index(axis)
        self.temp_scale = 0.01 if temp_c100 else 1.0
        self._last_seq: int | None = None

    def _parse(self, t: float) -> list[Sample]:
        """The frames completed by this feed. Several in one feed (a batched read) arrived one
        data period apart: the last is stamped ``t`` and each earlier one a period before."""
        frames = self._frames()
        n = len(frames)
        period = 1.0 / self.rate_hz
        return [self._sample(values, t - (n - 1 - k) * period) for k, values in enumerate(frames)]

    def _frames(self) -> list[list]:
        out: list[list] = []
        buf = self._buf
        while True:
            i = buf.find(HEADER)
            if i < 0:
                keep = 3  # a header may straddle two reads
                if len(buf) > keep:
                    self._discard(len(buf) - keep)
                return out
            if i:
                self._discard(i)
            if len(buf) < FRAME_LEN:
                return out
            frame = bytes(buf[:FRAME_LEN])
            (_, *values, crc) = FRAME_STRUCT.unpack(frame)
            if crc32_kvh(frame[:32]) != crc:
                self.stats.frames_bad += 1
                self._discard(1)
                continue
            del buf[:FRAME_LEN]
            self.stats.frames_ok += 1
            out.append(values)

    def _sample(self, values: list, t: float) -> GyroSample:
        gyro = values[0:3]
        status, seq, temp = values[6], values[7], values[8]
        if self._last_seq is not None and seq != (self._last_seq + 1) % 128:
            self.stats.seq_gaps += 1
        self._last_seq = seq
        v = gyro[self.axis] * self.scale
        valid = bool(status >> self.axis & 1) and math.isfinite(v)
        if self.delta:
            return GyroSample(
                t=t,
                yaw_rate=v * self.rate_hz,
                delta_angle=v,
                valid=valid,
                seq=seq,
                temperature=temp * self.temp_scale,
            )
        return GyroSample(t=t, yaw_rate=v, valid=valid, seq=seq, temperature=temp * self.temp_scale)


@dataclass(frozen=True, slots=True)
class KvhOptions(SerialOptions):
    """Options of :class:`KvhDsp1760` (and :class:`~drivers.base.SerialOptions`).

    Attributes
    ----------
    baudrate : int
        Line speed, bit/s (921600 for the 1750/1760).
    rotfmt, rotunits, rate_hz, axis, sign, temp_c100
        See :class:`KvhParser`.
    configure : bool
        Send ``=CONFIG,1``, ``=ROTFMT``, ``=ROTUNITS``, ``=DR``, ``=CONFIG,0`` after each open so
        the unit matches these options (command syntax from the ICD notes, not bench-tested).
    batch_s : float
        Read the stream in batches: after each read the port is left alone for this long (s of
        the driver's clock), so one wakeup and one read take ``batch_s · rate_hz`` frames (20 at
        1000 Hz), each stamped a data period before the next. 0 reads every frame as it comes.
        Keep it well under the control period: it adds up to ``batch_s`` to the gyro's delay.
    """

    baudrate: int = 921600
    rotfmt: Literal["delta", "rate"] = "delta"
    rotunits: Literal["rad", "deg"] = "rad"
    rate_hz: float = 1000.0
    axis: Literal["x", "y", "z"] = "z"
    sign: float = 1.0
    temp_c100: bool = False
    configure: bool = False
    batch_s: float = 0.02

    def __post_init__(self) -> None:
        SerialOptions.__post_init__(self)
        if not 0.0 <= self.batch_s <= 0.05:
            raise DriverConfigError(f"batch_s must be in [0, 0.05] s, got {self.batch_s!r}")
        if self.rate_hz not in DATA_RATES:
            raise DriverConfigError(
                f"rate_hz must be one of the unit's =DR rates {list(DATA_RATES)} Hz, got {self.rate_hz!r}"
            )
        if self.sign not in (1.0, -1.0):
            raise DriverConfigError(f"sign must be +1 or -1, got {self.sign!r}")


class KvhDsp1760(StreamDriver):
    """KVH DSP-1750/1760 on a serial port; samples :class:`GyroSample`."""

    kind = "gyro"
    Options = KvhOptions
    sample_type = GyroSample
    options: KvhOptions

    def _make_parser(self) -> KvhParser:
        o = self.options
        return KvhParser(o.rotfmt, o.rotunits, o.rate_hz, o.axis, o.sign, o.temp_c100, o.max_buffer, self.stats)

    def config_commands(self) -> bytes:
        """The ASCII configuration block sent when ``configure`` is set."""
        o = self.options
        lines = ["=CONFIG,1", f"=ROTFMT,{o.rotfmt.upper()}", f"=ROTUNITS,{o.rotunits.upper()}"]
        lines += [f"=DR,{int(o.rate_hz)}", "=CONFIG,0"]
        return "".join(line + "\r\n" for line in lines).encode("ascii")

    async def _session(self, transport: Transport) -> None:
        if self.options.configure:
            await transport.write(self.config_commands())
        hold = self.options.batch_s / self.speedup  # real s
        self.parser.reset()
        while True:
            data = await self._read(transport)
            self._publish(self.parser.feed(data, self.clock()))
            transport.hold(hold)
