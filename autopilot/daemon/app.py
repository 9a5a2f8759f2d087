"""Wiring of the daemon: config → drivers, thrusters, control loop, link, logs, systemd.

Start-up order: load and validate the config (errors before anything starts) → open the CAN bus
→ start the sensor drivers → start the loop (disarmed: zero thrust every cycle) → wait for
every sensor's first sample → READY=1. Shutdown (SIGTERM, SIGINT, or a fatal error):
STOPPING=1 → stop the loop → disarm, zero thrust, close the bus → close drivers, link, log.
"""

from __future__ import annotations

import asyncio
import contextlib
import gc
import logging
import os
import signal
import sys
from pathlib import Path
from typing import Any

from autopilot.config import VehicleConfig, load_vehicle
from autopilot.daemon import realtime
from autopilot.daemon.clock import Clock, ScaledClock
from autopilot.daemon.core import SENSORS, Autopilot
from autopilot.daemon.cyclelog import CycleLog
from autopilot.daemon.loop import Schedule
from autopilot.daemon.params import ParamStore, attach_params
from autopilot.daemon.paths import check_paths
from autopilot.daemon.sdnotify import SdNotify
from autopilot.errors import ConfigError
from drivers import registry
from drivers.errors import DriverError

log = logging.getLogger("autopilot")
SWITCH_INTERVAL_S = 0.001  # s a thread may keep the GIL once another wants it (CPython default 0.005)


def make_clock(cfg: VehicleConfig) -> Clock:
    c = cfg.daemon.clock
    speedup = float(os.environ.get("AUV_CLOCK_SPEEDUP", c.speedup))
    epoch = float(os.environ.get("AUV_CLOCK_EPOCH", c.epoch)) or None
    if speedup == 1.0 and epoch is None:
        return Clock()
    return ScaledClock(speedup, epoch)


class Daemon:
    def __init__(self, cfg: VehicleConfig, clock: Clock | None = None, cfg_path: str | None = None):
        self.cfg = cfg
        self.cfg_path = cfg_path
        self.clock = clock or make_clock(cfg)
        self.sd = SdNotify()
        self.sensors: dict = {}
        self.thrusters: Any = None  # the thrusters driver, once built (drivers share no typed base)
        self.cycle_log: CycleLog | None = None
        self.autopilot: Autopilot | None = None
        self.schedule: Schedule | None = None
        self.link = None
        self.params: ParamStore | None = None  # attach_params' store, owned here, not by the link
        self._wd_interval = SdNotify.watchdog_interval()
        self._wd_last = 0.0

    # -- construction (errors here are config errors, before anything runs) ----------------
    def build(self) -> None:
        d = self.cfg.daemon
        check_paths(self.cfg, self.cfg_path)
        for kind in SENSORS:
            spec = getattr(d.sensors, kind)
            self.sensors[kind] = (
                None if spec is None else self._create(kind, spec.driver, spec.options, f"daemon.sensors.{kind}")
            )
        self.thrusters = self._create("thrusters", d.thrusters.driver, d.thrusters.options, "daemon.thrusters")
        if d.log.enabled:
            self.cycle_log = CycleLog(d.log.dir, d.log.rotate_bytes, d.log.keep, d.log.flush_interval)
        self.autopilot = Autopilot(
            self.cfg, self.clock, self.sensors, self.thrusters, self.cycle_log, state_dir=d.state_dir
        )
        self.schedule = Schedule(self.clock, self.cfg.control.period)
        # the daemon owns the parameters: persisted overrides apply with or without a MAVLink link
        self.params = attach_params(self.cfg, self.autopilot)
        self.link = self._make_link()

    def _create(self, kind: str, name: str, options, key: str):
        try:
            return registry.create(kind, name, dict(options), self.clock)
        except DriverError as exc:
            raise ConfigError(str(exc), key=key, file=self.cfg_path) from exc

    def _make_link(self):
        """The MAVLink link, unless ``daemon.mavlink.endpoints`` is empty."""
        if not self.cfg.daemon.mavlink.endpoints:
            return None
        from autopilot.daemon.mavlink import make_link  # imported only when configured

        return make_link(self.cfg, self.autopilot, self.clock)

    # -- running ---------------------------------------------------------------------------
    def _after_cycle(self) -> None:
        ap, sch = self.autopilot, self.schedule
        if ap is None or sch is None:  # only a built daemon's schedule calls this
            return
        ap.overruns = sch.overruns
        ap.consecutive_overruns = sch.consecutive_overruns
        healthy = "loop_fault" not in ap.safety.active and "loop_exception" not in ap.safety.active
        ap.healthy = healthy
        if healthy and self._wd_interval is not None:
            now = self.clock.now() / self.clock.speedup
            if now - self._wd_last >= self._wd_interval:
                self.sd.watchdog()
                self._wd_last = now

    async def run(self, stop: asyncio.Event) -> int:
        ap, schedule = self.autopilot, self.schedule
        if ap is None or schedule is None:
            raise RuntimeError("Daemon.run() needs build() first")
        if self.cycle_log is not None:
            self.cycle_log.start()
        try:
            self.thrusters.open()
        except DriverError as exc:  # keep running disarmed: pre-arm reports "CAN bus not open"
            log.error("thrusters: %s", exc)
        for drv in self.sensors.values():
            if drv is not None:
                await drv.start()
        loop_task = asyncio.create_task(schedule.run(ap.cycle, self._after_cycle), name="control-loop")
        if self.link is not None:
            await self.link.start()
        # everything built so far lives as long as the daemon: out of the collector's sight, so that a
        # collection inside a cycle walks only what was made since, not every module and pymavlink table
        gc.collect()
        gc.freeze()
        # the link's and the logs' threads share the GIL with the loop: a thread that computes keeps
        # it up to the switch interval once the loop wants it (5 ms by default: half a period at 10x)
        switch = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        ready_task = asyncio.create_task(self._announce_ready(), name="ready")
        stop_task = asyncio.create_task(stop.wait(), name="stop")
        try:
            done, _ = await asyncio.wait({loop_task, stop_task}, return_when=asyncio.FIRST_COMPLETED)
            if loop_task in done and loop_task.exception() is not None:
                log.error("control loop died: %r", loop_task.exception())
                return 1
            return 0
        finally:
            self.sd.stopping()
            ready_task.cancel()
            stop_task.cancel()
            schedule.stop()
            loop_task.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await loop_task
            await self.close()
            gc.unfreeze()  # what was frozen may be garbage now (tests run many daemons in one process)
            sys.setswitchinterval(switch)

    async def _announce_ready(self) -> None:
        deadline = self.clock.now() + self.cfg.daemon.startup_timeout * self.clock.speedup
        while True:
            missing = [k for k, d in self.sensors.items() if d is not None and d.latest() is None]
            if not self.thrusters.is_open:
                missing.append("CAN bus")
            if not missing:
                self.sd.ready("running, disarmed")
                log.info("sensors and CAN up: READY")
                return
            if self.clock.now() >= deadline:
                self.sd.ready("degraded: no " + ", ".join(missing))
                log.warning("READY without %s", ", ".join(missing))
                return
            await asyncio.sleep(0.1)

    async def close(self) -> None:
        """Zero thrust before the bus closes, then everything else. Safe to call twice."""
        if self.autopilot is not None:
            self.autopilot.shutdown()
        if self.link is not None:
            with contextlib.suppress(Exception):
                await self.link.aclose()
        for drv in self.sensors.values():
            if drv is not None:
                with contextlib.suppress(Exception):
                    await drv.aclose()
        if self.cycle_log is not None:
            await asyncio.get_running_loop().run_in_executor(None, self.cycle_log.close)
        if self.params is not None:
            params, self.params = self.params, None
            await asyncio.get_running_loop().run_in_executor(None, params.close)
        self.sd.close()


async def main_async(config_path: Path) -> int:
    cfg = load_vehicle(config_path)
    daemon = Daemon(cfg, cfg_path=str(config_path))
    daemon.build()
    realtime.apply(cfg.daemon.realtime)  # before any thread starts: they inherit it
    stop = asyncio.Event()
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGTERM, signal.SIGINT):
        loop.add_signal_handler(sig, stop.set)
    return await daemon.run(stop)
