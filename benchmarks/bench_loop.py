"""One control cycle of the daemon, end to end: samples → estimate → controller → allocation →
DroneCAN frames on a python-can bus → CSV log record.

    python3 benchmarks/bench_loop.py [--cycles 10000] [--live-seconds 60] [--feed cycle|rates|both]

1. compute: ``Autopilot.cycle`` called back to back ``--cycles`` times (armed, ISMC, holding a
   depth), perf_counter per cycle → p50, p99, max; and the thread's CPU time per cycle, the
   estimator's share of it (EKF + predictor) and the machine's load average. ``--feed cycle``:
   one fresh sample per sensor per cycle; ``--feed rates``: the SITL's rates and latencies (the
   DVL's 75 ms makes the estimator roll back and replay in about a fifth of the cycles here; the
   replay count is printed: in the SITL it was 262 in 300 armed cycles) and the eight ESCs
   stream their esc.Status at the SITL's 10 Hz each, so every cycle's poll decodes about eight
   transfers (``cycle`` steps the ESC emulator every fifth cycle: one transfer per ESC then).
   Back to back the caches stay warm: in the SITL a cycle runs cold every 100 ms between the
   drivers, the link and other processes, and each part of it costs about twice as much CPU;
2. live: the real asyncio Schedule at 10 Hz for ``--live-seconds`` with the sensor fakes fed
   from a task → lateness p50/p99, CPU use (process time / wall time), resident memory.
Targets (issue 3): compute p99 < 1 ms, lateness p99 < 2 ms, < 2 % of one core at 10 Hz,
RSS < 60 MB. Figures go in the closing notes; nothing here is asserted.
"""

from __future__ import annotations

import argparse
import asyncio
import gc
import math
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

import can
import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from autopilot.config import load_vehicle  # noqa: E402
from autopilot.control.modes import Mode  # noqa: E402
from autopilot.daemon.api import Setpoint  # noqa: E402
from autopilot.daemon.clock import Clock, ManualClock  # noqa: E402
from autopilot.daemon.core import Autopilot  # noqa: E402
from autopilot.daemon.cyclelog import CycleLog  # noqa: E402
from autopilot.daemon.loop import Schedule  # noqa: E402
from drivers.base import SensorDriver  # noqa: E402
from drivers.samples import GyroSample, PressureSample, VelocitySample  # noqa: E402
from drivers.thrusters.dronecan import DroneCanThrusters  # noqa: E402
from sitl.esc_emulator import EscEmulator  # noqa: E402

P_ATM = 101_325.0  # Pa at the surface
ESC_STATUS_HZ = 10.0  # esc.Status per ESC, Hz: the SITL's (sitl.scenario.EscEmulation)


class PushedSensor(SensorDriver):
    """A sensor driver whose samples the benchmark pushes: no device, no reader task."""

    def __init__(self, sample_type: type, timeout: float):
        super().__init__(sample_type.__name__, {"timeout": timeout})
        self.sample_type = sample_type

    @property
    def running(self) -> bool:
        return True

    async def _session(self, transport):
        raise NotImplementedError("samples are pushed, not read")

    def push(self, sample) -> None:
        self._publish([sample])


class SurfaceFeed:
    """DVL, FOG and pressure samples of a vehicle at rest at the surface, stamped ``t``."""

    def __init__(self):
        self.t = 0.0
        self.dvl = PushedSensor(VelocitySample, 0.5)
        self.gyro = PushedSensor(GyroSample, 0.2)
        self.pressure = PushedSensor(PressureSample, 0.5)

    def sensors(self) -> dict:
        return {"dvl": self.dvl, "gyro": self.gyro, "pressure": self.pressure}

    def emit(self) -> None:
        self.dvl.push(VelocitySample(self.t, 0.0, 0.0, 0.0, True))
        self.gyro.push(GyroSample(self.t, 0.0))
        self.pressure.push(PressureSample(self.t, P_ATM, 10.0))

    def emit_at_rates(self, t0: float, t1: float) -> None:
        """The samples received in (t0, t1] at the SITL's rates: FOG 100 Hz, DVL 8 Hz (its 75 ms
        latency makes some of its samples older than what the filter fused last cycle: a
        replay), pressure 10 Hz, each stamped at its receipt time, in receipt order."""
        out = []
        for kind, hz, phase in (("gyro", 100.0, 0.0), ("dvl", 8.0, 0.003), ("pressure", 10.0, 0.045)):
            k = math.floor((t0 - phase) * hz) + 1
            while (t := phase + k / hz) <= t1:
                out.append((t, kind))
                k += 1
        for t, kind in sorted(out):
            if kind == "gyro":
                self.gyro.push(GyroSample(t, 0.0))
            elif kind == "dvl":
                self.dvl.push(VelocitySample(t, 0.0, 0.0, 0.0, True))
            else:
                self.pressure.push(PressureSample(t, P_ATM, 10.0))


def pct(xs, q):
    return float(np.percentile(np.asarray(xs), q))


def setup(clock, tmp):
    v = load_vehicle(ROOT / "config" / "cyclops.yaml")
    world = SurfaceFeed()
    th = DroneCanThrusters("bench", {"interface": "virtual", "channel": "bench", "status_timeout_s": 60.0}, clock)
    th.open()
    esc_bus = can.Bus(interface="virtual", channel="bench")
    esc = EscEmulator(esc_bus, status_rate_hz=ESC_STATUS_HZ)
    log = CycleLog(tmp, flush_interval=1.0)
    log.start()
    ap = Autopilot(v, clock, world.sensors(), th, log)
    gc.collect()
    gc.freeze()  # as the daemon does once it is built (autopilot.daemon.app)
    return v, world, th, esc, esc_bus, log, ap


def compute(n: int, feed: str = "cycle") -> None:
    clock = ManualClock(0.0)
    with tempfile.TemporaryDirectory() as tmp:
        v, world, th, esc, esc_bus, log, ap = setup(clock, tmp)
        for _ in range(12):
            world.emit()
        esc.step(0.0)
        ap.cycle()
        ap.request_arm("bench")
        ap.request_mode(Mode.ISMC, "bench")
        ap.set_setpoint(Setpoint(z=1.0), "bench")
        est_cpu = [0.0]
        for name in ("estimate", "predict"):  # the EKF's share: its thread CPU time inside the cycle
            real = getattr(ap.estimator, name)

            def timed(*a, _real=real, **kw):
                c0 = time.thread_time()
                try:
                    return _real(*a, **kw)
                finally:
                    est_cpu[0] += time.thread_time() - c0

            setattr(ap.estimator, name, timed)
        times, cpu, ekf = [], [], []
        load0 = os.getloadavg()
        for k in range(n):
            clock.t += 0.1
            world.t = clock.t
            if feed == "rates":
                world.emit_at_rates(clock.t - 0.1, clock.t)
            else:
                world.emit()  # one sample per sensor per cycle (the listeners run too)
            if feed == "rates" or k % 5 == 0:  # rates: the ESCs stream every cycle, as in the SITL
                esc.step(clock.t)
            est_cpu[0] = 0.0
            t0, c0 = time.perf_counter(), time.thread_time()
            ap.cycle()
            cpu.append((time.thread_time() - c0) * 1e3)
            times.append((time.perf_counter() - t0) * 1e3)
            ekf.append(est_cpu[0] * 1e3)
        load1 = os.getloadavg()
        log.close()
        th.shutdown()
        esc_bus.shutdown()
    gc.unfreeze()  # this set-up is garbage now: collectable again (the live part builds its own)
    print(
        f"[feed: {feed}, estimator replays {ap.estimator.ekf.replays}] compute over {n} cycles: "
        f"p50 {pct(times, 50):.3f} ms, p99 {pct(times, 99):.3f} ms, "
        f"max {max(times):.3f} ms (target p99 < 1 ms); armed={ap.safety.armed} frames={th.stats.frames_sent}"
    )
    # wall time on a shared machine is mostly other processes' turn; the thread's CPU time is the
    # cycle's own cost. The machine's load average (1 min) before and after says how shared it was.
    print(
        f"  thread CPU: p50 {pct(cpu, 50):.3f} ms, p90 {pct(cpu, 90):.3f} ms, p99 {pct(cpu, 99):.3f} ms; "
        f"of it the estimator (EKF estimate + predictor) p50 {pct(ekf, 50):.3f} ms, p99 {pct(ekf, 99):.3f} ms; "
        f"load average {load0[0]:.1f} -> {load1[0]:.1f} on {os.cpu_count()} cores"
    )


async def live(seconds: float) -> None:
    clock = Clock()
    with tempfile.TemporaryDirectory() as tmp:
        v, world, th, esc, esc_bus, log, ap = setup(clock, tmp)
        stop = asyncio.Event()

        async def sensors():
            while not stop.is_set():
                world.t = clock.now()
                world.emit()
                esc.step(clock.now())
                await asyncio.sleep(0.02)

        feeder = asyncio.create_task(sensors())
        await asyncio.sleep(0.5)
        ap.request_arm("bench")
        ap.set_setpoint(Setpoint(z=1.0), "bench")
        sched = Schedule(clock, v.control.period)
        lat = []
        r0, c0, w0 = resource.getrusage(resource.RUSAGE_SELF), time.process_time(), time.monotonic()

        def cycle(late):
            lat.append(late * 1e3)
            ap.cycle(late)
            if len(lat) >= seconds / v.control.period:
                sched.stop()

        await sched.run(cycle)
        cpu, wall = time.process_time() - c0, time.monotonic() - w0
        stop.set()
        await feeder
        log.close()
        th.shutdown()
        esc_bus.shutdown()
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"live 10 Hz for {wall:.0f} s ({len(lat)} cycles): lateness p50 {pct(lat, 50):.3f} ms, "
        f"p99 {pct(lat, 99):.3f} ms, max {max(lat):.3f} ms (target p99 < 2 ms); overruns {sched.overruns}"
    )
    print(
        f"CPU {100 * cpu / wall:.2f} % of one core (loop + sensor feeder + ESC emulator; target < 2 %), "
        f"max RSS {rss:.1f} MB (target < 60 MB; includes numpy, python-can, matplotlib not loaded)"
    )
    _ = r0, statistics


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=10_000)
    ap.add_argument("--live-seconds", type=float, default=60.0)
    ap.add_argument(
        "--feed",
        choices=("cycle", "rates", "both"),
        default="both",
        help="cycle: one sample per sensor per cycle, all fresh; rates: the SITL's sensor rates and "
        "latencies (FOG 100 Hz, DVL 8 Hz 75 ms late: the estimator replays as in the SITL)",
    )
    a = ap.parse_args()
    for feed in ("cycle", "rates") if a.feed == "both" else (a.feed,):
        compute(a.cycles, feed)
    if a.live_seconds > 0:
        asyncio.run(live(a.live_seconds))


if __name__ == "__main__":
    main()
