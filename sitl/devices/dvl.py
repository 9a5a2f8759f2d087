"""Water Linked DVL-A50 on its TCP JSON port (``json_v3.1``), fed by the truth model.

Velocity reports at ``rate_hz``: body-frame (x forward, y starboard, z down) ν + Gaussian noise,
``velocity_valid`` while the flat bottom at ``bottom_depth`` is within 0.05 m..``max_altitude``
(altitude = bottom_depth − z; −1 and zero velocity without lock, as the A50 reports).
Dead-reckoning reports (``position_local``) at ``position_rate_hz``: the truth pose relative to
the pose at the last ``reset_dead_reckoning`` (start-up counts as one), in the frame of the
heading at that reset, plus a random-walk drift; ``std`` grows as the drift's 1σ. Commands
(``reset_dead_reckoning``, ``calibrate_gyro``, ``trigger_ping``, ``get_config``,
``set_config``) are answered with ``type: response``. Every line ends with CR LF, as the DVL's
(Water Linked's own TCP parser splits on ``"\\r\\n"``); commands may end with LF or CR LF.
"""

from __future__ import annotations

import asyncio
import json
import math

from drivers.dvl.waterlinked_json import EOL
from sitl.devices.base import TcpDeviceServer, truncate
from sitl.devices.encoders import encode_position_json, encode_response_json, encode_velocity_json
from sitl.scenario import DvlEmulation

MIN_ALTITUDE = 0.05  # m, closest bottom the A50 locks on
UNIX_EPOCH_OFFSET = 1.7e9  # s: simulated t = 0 is sent as this Unix time (µs fields)


class WaterLinkedDvlServer(TcpDeviceServer):
    """The DVL. ``dropout`` (settable): no reports at all (a DVL that lost power or its link).

    Parameters
    ----------
    spec : DvlEmulation
        Rates, latency, noise, bottom, bad-frame rate.
    host, port : str, int
        Listening address (the A50 serves port 16171).
    seed : int
        Noise seed.
    """

    def __init__(self, spec: DvlEmulation, host: str = "127.0.0.1", port: int = 16171, seed: int = 0) -> None:
        super().__init__("dvl", host, port, exclusive=False, seed=seed)
        self.spec = spec
        self.dropout = False
        self.config = {
            "speed_of_sound": 1475.0,
            "mounting_rotation_offset": 0.0,
            "acoustic_enabled": True,
            "dark_mode_enabled": False,
            "range_mode": "auto",
            "periodic_cycling_enabled": True,
        }
        self._next_v: float | None = None
        self._next_p: float | None = None
        self._last_v_t: float | None = None
        self._origin: tuple[float, float, float, float] | None = None
        self._t_reset = 0.0
        self._drift = [0.0, 0.0, 0.0]
        self._drift_t: float | None = None
        self._want_reset = False
        self.reports = 0
        self._rx: dict[asyncio.StreamWriter, bytes] = {}

    # ------------------------------------------------------------------ measurements

    def tick(self, t: float, x: tuple) -> None:
        """Take the measurements due at simulated time ``t`` (s) from truth ``x``."""
        s = self.spec
        if self._origin is None or self._want_reset:
            self._origin = (x[0], x[1], x[2], x[3])
            self._t_reset = t
            self._drift = [0.0, 0.0, 0.0]
            self._want_reset = False
        self._advance_drift(t)
        if self._next_v is None or self._next_p is None:  # both None until the first tick
            self._next_v, self._next_p = t, t
        while self._next_v <= t:
            self._next_v += 1.0 / s.rate_hz
            if not self.dropout:
                self._queue(t, self._velocity(t, x))
        while self._next_p <= t:
            self._next_p += 1.0 / s.position_rate_hz
            if not self.dropout:
                self._queue(t, self._position(t, x))

    def _queue(self, t: float, line: bytes) -> None:
        if self.chance(self.spec.bad_frame_rate):
            line = self._mangle(line)
            self.bad_frames_sent += 1
        self.frames_sent += 1
        self.reports += 1
        self.line.push(t + self.spec.latency, line)

    def _mangle(self, line: bytes) -> bytes:
        if self.rng.random() < 0.5:
            return truncate(line[: -len(EOL)], self.rng, EOL)  # cut short: no closing brace
        i = line.index(b":")
        return line[:i] + b"#" + line[i + 1 :]  # not JSON any more

    def _velocity(self, t: float, x: tuple) -> bytes:
        s = self.spec
        g = self.rng.gauss
        altitude = s.bottom_depth - x[2]
        valid = MIN_ALTITUDE <= altitude <= s.max_altitude
        dt_ms = 1000.0 / s.rate_hz if self._last_v_t is None else 1000.0 * (t - self._last_v_t)
        self._last_v_t = t
        unix_us = int((UNIX_EPOCH_OFFSET + t) * 1e6)
        if not valid:
            return encode_velocity_json(
                0.0,
                0.0,
                0.0,
                valid=False,
                altitude=-1.0,
                fom=10.0,
                time_ms=dt_ms,
                time_of_validity=unix_us,
                time_of_transmission=unix_us,
            )
        sig = s.velocity_noise
        var = sig * sig
        cov = [[var, 0.0, 0.0], [0.0, var, 0.0], [0.0, 0.0, var]]
        return encode_velocity_json(
            x[4] + g(0.0, sig),
            x[5] + g(0.0, sig),
            x[6] + g(0.0, sig),
            valid=True,
            altitude=round(altitude + g(0.0, 0.01), 3),
            fom=max(0.001, 2.0 * sig),
            covariance=cov,
            time_ms=round(dt_ms, 1),
            time_of_validity=unix_us,
            time_of_transmission=unix_us + int(1e6 * s.latency),
        )

    def _advance_drift(self, t: float) -> None:
        if self._drift_t is not None and t > self._drift_t:
            q = self.spec.position_drift * math.sqrt(t - self._drift_t)
            for i in range(3):
                self._drift[i] += self.rng.gauss(0.0, q)
        self._drift_t = t

    def _position(self, t: float, x: tuple) -> bytes:
        assert self._origin is not None  # set by tick() before any measurement
        x0, y0, z0, psi0 = self._origin
        c, s_ = math.cos(psi0), math.sin(psi0)
        dx, dy = x[0] - x0, x[1] - y0
        std = 0.01 + self.spec.position_drift * math.sqrt(max(0.0, t - self._t_reset))
        yaw = math.remainder(x[3] - psi0 + self.rng.gauss(0.0, self.spec.heading_noise), 2 * math.pi)
        return encode_position_json(
            c * dx + s_ * dy + self._drift[0],
            -s_ * dx + c * dy + self._drift[1],
            x[2] - z0 + self._drift[2],
            std=round(std, 4),
            yaw=yaw,
            ts=round(t, 3),
        )

    # ------------------------------------------------------------------ commands

    def on_disconnect(self, writer: asyncio.StreamWriter) -> None:
        self._rx.pop(writer, None)

    def on_data(self, data: bytes, writer: asyncio.StreamWriter) -> None:
        buf = self._rx.pop(writer, b"") + data
        *lines, rest = buf.split(b"\n")
        if not writer.is_closing():
            self._rx[writer] = rest[-4096:]
        for raw in lines:
            if raw.strip():
                self.write(writer, self._respond(raw))

    def _respond(self, raw: bytes) -> bytes:
        reply = encode_response_json
        try:
            cmd = json.loads(raw)
            name = cmd["command"]
        except (ValueError, KeyError, TypeError):
            return reply("", False, error="malformed command")
        if name == "reset_dead_reckoning":
            self._want_reset = True
            return reply(name)
        if name in ("calibrate_gyro", "trigger_ping"):
            return reply(name)
        if name == "get_config":
            return reply(name, result=dict(self.config))
        if name == "set_config":
            params = cmd.get("parameters")
            if not isinstance(params, dict) or any(k not in self.config for k in params):
                return reply(name, False, error="unknown or missing parameters")
            self.config.update(params)
            return reply(name)
        return reply(str(name), False, error=f"unknown command {name!r}")
