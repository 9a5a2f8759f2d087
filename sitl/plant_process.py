"""The SITL plant process: the simulated Cyclops, its sensors and ESCs, on their real wires.

Run::

    python -m sitl.plant_process --vehicle config/cyclops.yaml --sitl-config config/sitl.yaml \\
        --scenario tank-step [--speedup N] [--epoch E] [--truth-log PATH] [--can auto] \\
        [--ports config|auto] [--duration S] [--ready-file PATH]

Time is the shared :class:`autopilot.daemon.clock.ScaledClock`: t = speedup·(monotonic − epoch),
with ``--speedup``/``--epoch`` or the daemon's environment ``AUV_CLOCK_SPEEDUP`` /
``AUV_CLOCK_EPOCH`` (epoch in CLOCK_MONOTONIC seconds; default: now). Every step of
h = period/substeps (≤ 10 ms, simulated) the truth model (:func:`sitl.plant.advance`, the
vehicle's parameters with the scenario's ``drag_factor`` and ``buoyancy``) is integrated with
the body force B·u of the thrusts u the ESC emulator obeys now (thruster i = ESC
``esc_indices[i]`` of the daemon's thruster options), plus the scenario's disturbances.

Sensors are served on loopback where the SITL config's driver options point (``--ports auto``:
free ports, reported): Water Linked A50 JSON over TCP, KVH DSP-1760 frames and a Keller
Series 30 on TCP ports the daemon opens as pyserial ``socket://`` URLs. CAN: see
:mod:`sitl.can_link` (``--can`` or ``AUV_SITL_CAN``).

Standard output, one line each (the orchestrator reads them)::

    CAN: vcan0 (socketcan)                    | CAN: slcan over pty /tmp/auv-sitl/slcan
    SITL-PLANT READY {json}                   endpoints, and the daemon option overrides
    SITL-PLANT FAULT {"t": s, "kind": k, "on": bool, "thrusters": [...]}
    SITL-PLANT LAG {"t": s, "lag_real_s": s, "held": bool, ...}   the speedup is not held
    SITL-PLANT EXIT {json}                    counters, and how far behind the clock it ran

How far behind: after each catch-up the plant's own simulated time is compared with the shared
clock (:class:`LagMeter`). A machine that cannot hold the speedup (too little CPU for the plant's
share of it) shows as a lag that grows; the plant says so (``LAG`` lines, ``held: false`` once the
lag passes :data:`LAG_LIMIT_REAL`) instead of letting late sensor bytes look like sensor faults to
the daemon. The orchestrator then reduces the speedup (:mod:`sitl.fullstack`).

The truth log (CSV, header row, flushed every 0.5 s of wall time) has columns
``t, x, y, z, psi, u, v, w, r, T0..T7, F_u, F_v, F_w, T_r, faults``: simulated time (s),
η (m, m, m, rad; NED, z down), ν (m/s, rad/s), the eight thrusts obeyed (N), the body force B·u
(N, N·m; without disturbances) and the active fault kinds joined by ``+``.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import csv
import json
import math
import os
import signal
import sys
import time
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import numpy as np

from autopilot.config import VehicleConfig, load_vehicle
from autopilot.daemon.clock import ScaledClock
from drivers.thrusters.curve import RAW_MAX
from drivers.thrusters.dronecan import DroneCanThrusters
from sitl.can_link import ENV_VAR as CAN_ENV_VAR
from sitl.can_link import CanLink, resolve
from sitl.devices.dvl import WaterLinkedDvlServer
from sitl.devices.gyro import KvhGyroServer
from sitl.devices.pressure import KellerServer
from sitl.esc_emulator import EscEmulator
from sitl.plant import PlantCoeffs, advance
from sitl.resources import config_file
from sitl.scenario import FaultSpec, Scenario, load_scenario

CATCHUP_SLICE_REAL = 0.002
"""Longest stretch of integration (s, real) between two turns of the event loop when the plant
is behind: the sensors' sockets (the polled Keller link above all) are served at least this
often, whatever the lag."""
LAG_WARN_REAL = 0.03
"""A lag (s, real) past this is reported (``SITL-PLANT LAG``)."""
LAG_LIMIT_REAL = 0.08
LAG_LIMIT_SIM = 0.05
"""A lag past max(LAG_LIMIT_REAL, LAG_LIMIT_SIM / speedup) real seconds means the machine does not
hold the speedup: sensor bytes are that late. Well inside the daemon's shortest timeouts, so the
orchestrator hears of it before any sensor could look stale: its stale floor
(autopilot.daemon.core.STALE_FLOOR_REAL) above 1x, a quarter of the gyro's 0.2 s (simulated)
below 1x, where the clock is slower than real time (a qemu guest)."""
LAG_REPORT_EVERY_REAL = 1.0
ESC_TIMEOUT_FLOOR_REAL = 0.1
"""The shortest command timeout (s, real) an emulated ESC gets on a sped-up clock. A stall of the
whole machine stops the daemon and the plant together; the plant then integrates the stalled time
without commands, as the world would if the daemon had stopped. The floor is longer than any
stall the plant still calls held (:data:`LAG_LIMIT_REAL`) plus a control period at 10x, so a
hiccup of the machine does not stop thrusters the world would not have seen stop (the daemon
floors its sensor timeouts for the same reason). A stall of the plant alone needs no floor: the
commands sent meanwhile count from when they reached the bus, on the shared clock."""
PARENT_CHECK_REAL = 0.5
LOG_FLUSH_WALL_S = 0.5
TRUTH_COLUMNS = (
    "t",
    "x",
    "y",
    "z",
    "psi",
    "u",
    "v",
    "w",
    "r",
    *(f"T{i}" for i in range(8)),
    "F_u",
    "F_v",
    "F_w",
    "T_r",
    "faults",
)


class PlantEsc(EscEmulator):
    """The ESC emulator with the per-step arithmetic in plain floats: the plant asks every ESC
    for its thrust and current at every step (1000 steps per real second at speedup 10), and
    numpy on scalars (~10 µs a call) made that most of the plant's CPU."""

    def __init__(self, *a, **kw) -> None:
        super().__init__(*a, **kw)
        self._thrust_of: dict[int, dict[int, float]] = {e: {} for e in self.esc_indices}

    def command(self, esc_index: int) -> float:
        return max(-1.0, min(1.0, self._active_raw(esc_index) / RAW_MAX))

    def steady_thrust(self, esc_index: int) -> float:  # the spin-up lag (base class) applies to this
        raw = self._active_raw(esc_index)
        cache = self._thrust_of[esc_index]
        f = cache.get(raw)
        if f is None:
            if len(cache) > 4096:
                cache.clear()
            f = cache[raw] = float(self.curves[esc_index].thrust_from_raw(raw))
        return f


class LagMeter:
    """How far the plant runs behind the shared clock, in real seconds.

    ``observe(lag_sim)`` after every catch-up: lag = clock time − the plant's simulated time
    (s, simulated; below one step when the machine keeps up). Reports (``SITL-PLANT LAG``, with
    the clock's time ``t_clock`` and ``held`` for that report's window) at most once per
    :data:`LAG_REPORT_EVERY_REAL` while the lag is past :data:`LAG_WARN_REAL`; ``held`` (the
    summary's) turns False for good once the lag passed the limit (:data:`LAG_LIMIT_SIM`) at or
    after the clock's simulated time ``held_from`` (before the scenario starts, while the daemon starts up and takes the
    CPU, nothing is flown: a lag then is reported only).
    """

    def __init__(self, speedup: float, say=None, clock_real=time.monotonic, held_from: float = 0.0) -> None:
        self.speedup = float(speedup)
        self.limit_real = max(LAG_LIMIT_REAL, LAG_LIMIT_SIM / self.speedup)
        self.held_from = held_from
        self.say = say or _say
        self.clock_real = clock_real
        self.max_real = 0.0
        self.held = True
        self.reports = 0
        self.behind_real = 0.0  # real s spent with a lag past LAG_WARN_REAL
        self._window_max = 0.0
        self._last_report = -math.inf
        self._last_obs: float | None = None

    def observe(self, lag_sim: float, t_sim: float) -> None:
        lag = max(0.0, lag_sim) / self.speedup
        now = self.clock_real()
        if self._last_obs is not None and lag > LAG_WARN_REAL:
            self.behind_real += now - self._last_obs
        self._last_obs = now
        self.max_real = max(self.max_real, lag)
        self._window_max = max(self._window_max, lag)
        if lag > self.limit_real and t_sim + lag_sim >= self.held_from:  # the clock's time, not the plant's
            self.held = False
        if self._window_max > LAG_WARN_REAL and now - self._last_report >= LAG_REPORT_EVERY_REAL:
            self.reports += 1
            self._last_report = now
            self.say(
                "SITL-PLANT LAG",
                {
                    "t": round(t_sim, 3),
                    "t_clock": round(t_sim + lag_sim, 3),
                    "lag_real_s": round(self._window_max, 4),
                    "lag_sim_s": round(self._window_max * self.speedup, 4),
                    "speedup": self.speedup,
                    "held": self._window_max <= self.limit_real,
                },
            )
            self._window_max = 0.0

    def summary(self) -> dict:
        return {
            "lag_max_real_s": round(self.max_real, 4),
            "behind_real_s": round(self.behind_real, 3),
            "speedup_held": self.held,
            "lag_reports": self.reports,
        }


def _say(tag: str, payload: Any = None) -> None:
    line = tag if payload is None else f"{tag} {json.dumps(payload, separators=(',', ':'))}"
    print(line, flush=True)


def socket_address(url: str, what: str) -> tuple[str, int]:
    """``socket://host:port`` → (host, port).

    Raises
    ------
    ValueError
        Not a ``socket://`` URL (the plant serves serial devices on TCP only).
    """
    parts = urlsplit(url)
    if parts.scheme != "socket" or not parts.hostname or parts.port is None:
        raise ValueError(f"{what}: the plant serves serial devices as socket://HOST:PORT, got url {url!r}")
    return parts.hostname, parts.port


class Plant:
    """Truth state, forces, faults and the devices, advanced in fixed steps of simulated time.

    Parameters
    ----------
    vehicle : VehicleConfig
        The vehicle file: model (truth parameters before the scenario's changes), allocation.
    sitl : VehicleConfig
        The SITL config: the daemon's driver options (ports, units, ESC mapping, curves).
    scn : Scenario
        Disturbances, plant errors, emulation specs, faults.
    clock : ScaledClock
        Shared time base.
    link : CanLink
        The plant side of the CAN link.
    any_port : bool
        Listen on free ports instead of the configured ones.
    """

    def __init__(
        self,
        vehicle: VehicleConfig,
        sitl: VehicleConfig,
        scn: Scenario,
        clock: ScaledClock,
        link: CanLink,
        *,
        any_port: bool = False,
    ) -> None:
        self.scn = scn
        self.clock = clock
        self.link = link
        self.coeffs = PlantCoeffs.from_params(scn.plant_params(vehicle.model))
        self.B = [list(map(float, row)) for row in vehicle.allocation.allocator().B]
        d = scn.disturbance
        self.a_sin, self.omega, self.d_const, self.d_rand = d.forces()
        self.phase = d.sinusoid.phase
        self._rand_rng = np.random.default_rng([scn.seed, 1])
        self._rand_k: int | None = None
        self._rand: tuple[float, ...] = (0.0,) * 4  # this period's random force (N, N·m)
        pose = scn.sitl.initial if scn.sitl.initial is not None else scn.reference.start
        self.x = (*(float(q) for q in pose), 0.0, 0.0, 0.0, 0.0)
        self.h = scn.period / scn.substeps
        self.t = math.floor(clock.now() / self.h) * self.h  # on the step grid of simulated time
        self.u: tuple[float, ...] = (0.0,) * 8  # thrusts obeyed (N), one per thruster
        self.F: tuple[float, ...] = (0.0,) * 4  # their body force B·u (N, N·m)

        ds = sitl.daemon
        thr = DroneCanThrusters("plant-view", dict(ds.thrusters.options))  # parses; opens nothing
        self.esc_of_thruster = thr.esc_indices
        curves = {e: thr.curves[i] for i, e in enumerate(thr.esc_indices)}
        es = scn.sitl.escs
        self.esc = PlantEsc(
            link.bus,
            thr.esc_indices,
            curves,
            status_rate_hz=es.status_rate_hz,
            command_timeout_s=max(es.command_timeout_s, ESC_TIMEOUT_FLOOR_REAL * clock.speedup),
            spinup_tau_s=es.spinup_tau_s,
            arrival_clock=clock.now,
            water_temperature_c=scn.sitl.pressure.temperature,
        )

        sensors = ds.sensors
        for kind in ("dvl", "gyro", "pressure"):
            if getattr(sensors, kind) is None:
                raise ValueError(f"the SITL config has no daemon.sensors.{kind}")
        dvl_o, gyro_o, pres_o = (dict(getattr(sensors, k).options) for k in ("dvl", "gyro", "pressure"))
        seed = scn.seed
        self.dvl = WaterLinkedDvlServer(
            scn.sitl.dvl,
            str(dvl_o.get("host", "127.0.0.1")),
            0 if any_port else int(dvl_o.get("port", 16171)),
            seed=seed * 10 + 1,
        )
        host, port = socket_address(str(gyro_o.get("url", "")), "daemon.sensors.gyro.options.url")
        self.gyro = KvhGyroServer(scn.sitl.gyro, gyro_o, host, 0 if any_port else port, seed=seed * 10 + 2)
        host, port = socket_address(str(pres_o.get("url", "")), "daemon.sensors.pressure.options.url")
        rho = scn.sitl.pressure.water_density or ds.estimator.water_density
        self.pressure = KellerServer(
            scn.sitl.pressure,
            pres_o,
            rho,
            ds.estimator.gravity,
            lambda: self.x,
            clock.now,
            host,
            0 if any_port else port,
            seed=seed * 10 + 3,
        )
        self.devices = (self.dvl, self.gyro, self.pressure)
        self.faults: tuple[FaultSpec, ...] = scn.faults
        self._active = (False,) * len(self.faults)
        self.steps = 0
        self.lag_events = 0
        self.lag = LagMeter(clock.speedup)

    # ------------------------------------------------------------------ setup

    async def start(self) -> None:
        for d in self.devices:
            await d.start()

    def endpoints(self) -> dict:
        """Where the daemon must look: the option overrides for the SITL config."""
        return {
            "sensors": {
                "dvl": {"host": self.dvl.host, "port": self.dvl.port},
                "gyro": {"url": f"socket://{self.gyro.host}:{self.gyro.port}"},
                "pressure": {"url": f"socket://{self.pressure.host}:{self.pressure.port}"},
            },
            "thrusters": self.link.daemon_options(),
        }

    async def aclose(self) -> None:
        for d in self.devices:
            await d.aclose()

    # ------------------------------------------------------------------ stepping

    def _disturbance(self, t: float) -> tuple[float, float, float, float]:
        k = math.floor(t / self.scn.period + 1e-9)
        if k != self._rand_k:
            self._rand_k = k
            if any(self.d_rand):
                draw = self._rand_rng.uniform(-1.0, 1.0, 4)
                self._rand = tuple(float(a * q) for a, q in zip(self.d_rand, draw, strict=True))
        c, r = self.d_const, self._rand
        return (c[0] + r[0], c[1] + r[1], c[2] + r[2], c[3] + r[3])

    def step(self) -> None:
        """One integration step of h (s, simulated) with the thrusts obeyed at its start."""
        t, h = self.t, self.h
        self.esc.step(t)
        u = tuple(self.esc.thrust(e) for e in self.esc_of_thruster)
        F = tuple(sum(b * q for b, q in zip(row, u, strict=True)) for row in self.B)
        self.u, self.F = u, F
        if t < self.scn.sitl.hold_until:
            self.x = (*self.x[:4], 0.0, 0.0, 0.0, 0.0)
        else:
            d = self._disturbance(t)
            total = (F[0] + d[0], F[1] + d[1], F[2] + d[2], F[3] + d[3])
            x = advance(self.x, total, self.coeffs, t, h, 1, self.a_sin, self.omega, self.phase)
            if self.scn.sitl.surface and x[2] < 0.0:
                x = (x[0], x[1], 0.0, x[3], x[4], x[5], max(x[6], 0.0), x[7])
            self.x = x
        self.t = t + h
        self.steps += 1
        self._update_faults(self.t)
        for dev in (self.dvl, self.gyro):
            dev.tick(self.t, self.x)

    def pump(self, now: float) -> None:
        for d in self.devices:
            d.pump(now)

    # ------------------------------------------------------------------ faults

    def active_kinds(self) -> list[str]:
        return sorted({f.kind for f, on in zip(self.faults, self._active, strict=True) if on})

    def _update_faults(self, t: float) -> None:
        if not self.faults:
            return
        active = tuple(f.active(t) for f in self.faults)
        if active == self._active:
            return
        for f, was, now in zip(self.faults, self._active, active, strict=True):
            if was != now:
                _say("SITL-PLANT FAULT", {"t": round(t, 3), "kind": f.kind, "on": now, "thrusters": list(f.thrusters)})
        self._active = active
        on = [f for f, a in zip(self.faults, active, strict=True) if a]
        kinds = {f.kind for f in on}
        self.dvl.dropout = "dvl_dropout" in kinds
        self.gyro.dropout = "gyro_dropout" in kinds
        self.pressure.dropout = "pressure_dropout" in kinds
        self.pressure.garbage = "pressure_garbage" in kinds
        for kind, target in (
            ("thruster_silent", self.esc.silent),
            ("thruster_dead", self.esc.dead),
            ("thruster_stuck", self.esc.stuck),
        ):
            target.clear()
            target.update(self.esc_of_thruster[k] for f in on if f.kind == kind for k in f.thrusters)
        self.link.set_bus_off("can_bus_off" in kinds)

    # ------------------------------------------------------------------ run

    async def run(
        self, stop: asyncio.Event, truth_log: TruthLog | None, duration: float | None, parent: int | None = None
    ) -> None:
        """Keep the truth up with the clock until ``stop`` is set (or ``duration``, s simulated,
        or process ``parent`` is gone). When behind, integrate in slices of at most
        :data:`CATCHUP_SLICE_REAL` real seconds with the event loop (the sensors' sockets) served
        in between, and measure the lag (:class:`LagMeter`)."""
        clock = self.clock
        next_parent_check = time.monotonic() + PARENT_CHECK_REAL
        while not stop.is_set():
            now = clock.now()
            slice_end = time.monotonic() + CATCHUP_SLICE_REAL
            behind = False
            while self.t + self.h <= now:
                self.step()
                if truth_log is not None:
                    truth_log.maybe_write(self)
                if time.monotonic() >= slice_end:
                    behind = self.t + self.h <= now
                    break
            self.pump(now)
            self.lag.observe(clock.now() - self.t, self.t)
            if truth_log is not None:
                truth_log.maybe_flush()
            if duration is not None and self.t >= duration:
                return
            if parent is not None and time.monotonic() >= next_parent_check:
                next_parent_check = time.monotonic() + PARENT_CHECK_REAL
                if os.getppid() != parent:  # the orchestrator is gone (even by SIGKILL): so are we
                    _say("SITL-PLANT ORPHANED", {"t": round(self.t, 3), "parent": parent})
                    return
            if behind:
                self.lag_events += 1
                await asyncio.sleep(0)
            else:
                await clock.sleep_until(self.t + self.h)


class TruthLog:
    """The truth CSV: one row every ``period`` s (simulated), flushed every 0.5 s of wall time."""

    def __init__(self, path: Path, period: float) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.period = period
        self._f = path.open("w", newline="", encoding="utf-8")
        self._w = csv.writer(self._f)
        self._w.writerow(TRUTH_COLUMNS)
        self._next: float | None = None
        self._flushed = time.monotonic()
        self.rows = 0

    def maybe_write(self, p: Plant) -> None:
        if self._next is not None and p.t < self._next - 1e-9:
            return
        self._next = (p.t if self._next is None else self._next) + self.period
        x = p.x
        self._w.writerow(
            [
                f"{p.t:.4f}",
                *(f"{q:.6g}" for q in x),
                *(f"{q:.4f}" for q in p.u),
                *(f"{q:.4f}" for q in p.F),
                "+".join(p.active_kinds()),
            ]
        )
        self.rows += 1

    def maybe_flush(self) -> None:
        if time.monotonic() - self._flushed >= LOG_FLUSH_WALL_S:
            self.flush()

    def flush(self) -> None:
        self._f.flush()
        self._flushed = time.monotonic()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            self._f.close()


def read_truth_log(path: str | Path) -> dict[str, np.ndarray]:
    """Read a truth log back: column name → array (``faults`` stays a list of strings)."""
    with Path(path).open(newline="", encoding="utf-8") as f:
        rows = list(csv.reader(f))
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    out: dict[str, Any] = {}
    for i, name in enumerate(header):
        col = [r[i] for r in body]
        out[name] = col if name == "faults" else np.array([float(v) for v in col])
    return out


# ---------------------------------------------------------------------- CLI


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sitl.plant_process", description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--vehicle",
        default=str(config_file("cyclops.yaml")),
        help="vehicle file: truth parameters and allocation (default: %(default)s)",
    )
    ap.add_argument(
        "--sitl-config",
        default=str(config_file("sitl.yaml")),
        help="the daemon's SITL config: ports, driver options (default: %(default)s)",
    )
    ap.add_argument("--scenario", required=True, help="scenario name in config/scenarios or a YAML path")
    ap.add_argument("--speedup", type=float, default=None, help="simulated/real time (env AUV_CLOCK_SPEEDUP; 1)")
    ap.add_argument(
        "--epoch",
        type=float,
        default=None,
        help="CLOCK_MONOTONIC s at simulated t = 0 (env AUV_CLOCK_EPOCH; default now)",
    )
    ap.add_argument("--truth-log", default=None, help="truth CSV path (default: none)")
    ap.add_argument(
        "--can",
        default=None,
        help="auto | vcan0 | socketcan:IF | slcan[-pty][:PATH] | "
        f"slcan-tcp[:HOST:PORT] (env {CAN_ENV_VAR}; default auto)",
    )
    ap.add_argument(
        "--ports",
        choices=("config", "auto"),
        default="config",
        help="listen where the SITL config says, or on free ports (reported in READY)",
    )
    ap.add_argument("--duration", type=float, default=None, help="exit at this simulated time, s")
    ap.add_argument("--ready-file", default=None, help="also write the READY json here")
    ap.add_argument(
        "--parent",
        type=int,
        default=None,
        help="exit when this process (the orchestrator) is gone, even if it was killed",
    )
    return ap


def _env_float(name: str) -> float | None:
    v = os.environ.get(name, "").strip()
    return float(v) if v else None


async def amain(args: argparse.Namespace) -> int:
    vehicle = load_vehicle(args.vehicle, check_sampled=False)
    sitl = load_vehicle(args.sitl_config, check_sampled=False)
    scn = load_scenario(args.scenario)
    speedup = args.speedup if args.speedup is not None else (_env_float("AUV_CLOCK_SPEEDUP") or 1.0)
    epoch = args.epoch if args.epoch is not None else _env_float("AUV_CLOCK_EPOCH")
    clock = ScaledClock(speedup, epoch)
    thr_opts = dict(sitl.daemon.thrusters.options)
    choice = resolve(
        args.can if args.can is not None else os.environ.get(CAN_ENV_VAR), thr_opts, any_port=args.ports == "auto"
    )
    link = CanLink(choice, int(thr_opts.get("bitrate", 1_000_000)))
    _say(f"CAN: {link.label}")
    plant = None
    truth_log = None
    try:
        plant = Plant(vehicle, sitl, scn, clock, link, any_port=args.ports == "auto")
        await plant.start()
        if args.truth_log:
            truth_log = TruthLog(Path(args.truth_log), scn.sitl.truth_log_period)
        ready = {
            "scenario": scn.name,
            "speedup": clock.speedup,
            "epoch": clock.epoch,
            "t": round(clock.now(), 4),
            "can": link.label,
            "daemon_options": plant.endpoints(),
            "truth_log": str(truth_log.path) if truth_log else None,
        }
        if args.ready_file:
            Path(args.ready_file).write_text(json.dumps(ready))
        _say("SITL-PLANT READY", ready)
        stop = asyncio.Event()
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGTERM, signal.SIGINT):
            loop.add_signal_handler(sig, stop.set)
        await plant.run(stop, truth_log, args.duration, args.parent)
        return 0
    finally:
        if plant is not None:
            await plant.aclose()
            _say(
                "SITL-PLANT EXIT",
                {
                    "t": round(plant.t, 3),
                    "steps": plant.steps,
                    "lag_events": plant.lag_events,
                    "esc_transfers": plant.esc.transfers_received,
                    "dvl_reports": plant.dvl.reports,
                    "gyro_frames": plant.gyro.frames_sent,
                    "pressure_requests": plant.pressure.requests,
                    **plant.lag.summary(),
                },
            )
        if truth_log is not None:
            truth_log.close()
        link.close()


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return asyncio.run(amain(args))
    except (OSError, ValueError) as exc:
        print(f"sitl.plant_process: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    with contextlib.suppress(KeyboardInterrupt):
        sys.exit(main())
