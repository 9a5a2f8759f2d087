"""The plant process as a subprocess, read and commanded through the REAL drivers built from
config/sitl.yaml's options (with the plant's free ports): rates and values in simulated time,
heave thrust moves the truth down, bad frames are survived, faults come at their times,
speedup 10."""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import signal
import time

import numpy as np
from plant_harness import SITL_YAML, write_scenario

from autopilot.config import load_vehicle
from drivers import registry
from drivers.samples import GyroSample, PositionSample, PressureSample, VelocitySample
from drivers.thrusters.dronecan import DroneCanThrusters
from sitl.plant_process import read_truth_log

P_ATM = 101325.0


class Rig:
    """The three sensor drivers and the thruster driver on the plant, all on its clock; every
    sample is kept with its (simulated) receive time."""

    def __init__(self, plant) -> None:
        self.plant = plant
        self.clock = plant.clock()
        self.sensors = {
            k: registry.create(k, plant.driver_name(k), plant.options(k), self.clock)
            for k in ("dvl", "gyro", "pressure")
        }
        self.thr = DroneCanThrusters("thr", plant.options("thrusters"), clock=self.clock)
        self.samples: dict[type, list] = {VelocitySample: [], PositionSample: [], GyroSample: [], PressureSample: []}
        self.thrusts = [0.0] * 8
        self.sending = True  # False: the cycle sends no command (a daemon that stalls)
        self.fresh_log: list[tuple[float, tuple[bool, ...]]] = []
        self._tasks: list[asyncio.Task] = []

    async def __aenter__(self) -> Rig:
        for drv in self.sensors.values():
            orig = drv._publish

            def publish(samples, orig=orig):
                for s in samples:
                    self.samples[type(s)].append(s)
                orig(samples)

            drv._publish = publish
            await drv.start()
        self.thr.open()
        self._tasks.append(asyncio.create_task(self._thruster_loop()))
        return self

    def _thruster_tick(self) -> None:
        if self.sending:
            self.thr.command(self.thrusts)
        self.thr.poll()
        self.fresh_log.append((self.clock.now(), self.thr.fresh()))

    async def _thruster_loop(self) -> None:
        while True:  # the daemon's cycle: command and poll every 100 ms of simulated time
            # in a thread: a CAN write into a full pty blocks (pyserial write_timeout), and on a
            # loaded machine that stalled every sensor driver of this event loop with it
            await asyncio.to_thread(self._thruster_tick)
            await asyncio.sleep(0.1 / self.clock.speedup)

    async def __aexit__(self, *exc) -> None:
        for t in self._tasks:
            t.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await t
        self.thr.shutdown()
        for drv in self.sensors.values():
            await close_driver(drv)

    async def until(self, t_sim: float) -> None:
        """Wait until simulated time ``t_sim`` (s)."""
        await self.clock.sleep_until(t_sim)

    def rate(self, kind: type, t0: float, t1: float) -> float:
        """Samples per simulated second received in [t0, t1)."""
        n = sum(1 for s in self.samples[kind] if t0 <= s.t < t1)
        return n / (t1 - t0)


async def close_driver(drv, patience: float = 2.0) -> None:
    """``drv.aclose()``, re-cancelling what is left if it hangs.

    On Python 3.11 ``asyncio.wait_for`` returns the result instead of raising when a
    cancellation races with its future completing (gh-86296, fixed in 3.12): a Keller poll task
    cancelled just as a reply arrives keeps polling, and ``KellerSeries30.aclose`` waits for it
    forever. Reported; this keeps the tests from hanging on it.
    """
    closing = asyncio.ensure_future(drv.aclose())
    deadline = asyncio.get_running_loop().time() + 10 * patience
    while asyncio.get_running_loop().time() < deadline:
        done, _ = await asyncio.wait({closing}, timeout=patience)
        if done:
            return closing.result()
        for t in asyncio.all_tasks():
            if t is not asyncio.current_task() and t is not closing:
                t.cancel()
    raise AssertionError(f"{drv.name}: aclose() did not finish")


def run(coro, timeout: float = 40.0):
    """Run a test body; a hang fails (naming the pending tasks) instead of blocking the suite."""

    async def guarded():
        try:
            return await asyncio.wait_for(coro, timeout)
        except TimeoutError:
            pending = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
            stacks = "\n".join(f"{t.get_name()}: {t.get_stack(limit=3)}" for t in pending)
            raise AssertionError(f"test body hung for {timeout} s; pending tasks:\n{stacks}") from None

    return asyncio.run(guarded())


def test_sensors_arrive_with_plausible_values_and_rates(plant, tmp_path):
    path = write_scenario(
        tmp_path,
        "rates",
        sitl={
            "surface": True,
            "dvl": {"bottom_depth": 5.0, "velocity_noise": 0.01, "rate_hz": 8.0, "position_rate_hz": 5.0},
            "gyro": {"noise": 1e-4},
            "pressure": {"noise": 10.0, "temperature": 15.0},
        },
    )
    p = plant(path, 2.0)

    async def go():
        async with Rig(p) as rig:
            await rig.until(5.0)
            return rig

    rig = run(go())
    t0, t1 = 1.0, 5.0  # after the drivers' first connect
    assert 6.0 <= rig.rate(VelocitySample, t0, t1) <= 10.0
    assert 3.5 <= rig.rate(PositionSample, t0, t1) <= 6.5
    assert 80.0 <= rig.rate(GyroSample, t0, t1) <= 120.0
    assert rig.rate(PressureSample, t0, t1) > 1.0  # polled by the driver at its own rate
    v = [s for s in rig.samples[VelocitySample] if s.t >= t0]
    assert all(s.valid for s in v)
    vx = np.array([s.vx for s in v])
    assert abs(vx.mean()) < 0.01 and 0.003 < vx.std() < 0.03  # σ = 0.01 m/s around a vehicle at rest
    assert all(abs(s.altitude - 5.0) < 0.1 for s in v)  # the tank floor at 5 m, vehicle at the surface
    pos = rig.samples[PositionSample][-1]
    assert pos.valid and math.hypot(pos.x, pos.y) < 0.2
    g = [s for s in rig.samples[GyroSample] if s.t >= t0]
    assert all(s.valid for s in g) and abs(np.mean([s.yaw_rate for s in g])) < 1e-3
    assert rig.sensors["gyro"].stats.seq_gaps == 0
    pr = [s for s in rig.samples[PressureSample] if s.t >= t0]
    assert all(abs(s.pressure - P_ATM) < 100.0 for s in pr)  # at the surface: p_atm ± noise
    assert all(abs(s.temperature - 15.0) < 0.01 for s in pr)
    assert all(all(f) for t, f in rig.fresh_log if t0 <= t)  # every ESC's status, all along


def test_heave_thrust_moves_the_truth_down(plant, tmp_path):
    p = plant(write_scenario(tmp_path, "heave", buoyancy=2.5), 5.0)
    B = load_vehicle(SITL_YAML, check_sampled=False).allocation.allocator()

    async def go():
        async with Rig(p) as rig:
            await rig.until(1.0)
            rig.thrusts = [float(q) for q in B.allocate(np.array([0.0, 0.0, 40.0, 0.0])).u]
            await rig.until(8.0)
            rig.thrusts = [0.0] * 8
            await rig.until(8.5)
            return rig

    rig = run(go())
    log = read_truth_log(p.ready["truth_log"])
    t, z, F_w = log["t"], log["z"], log["F_w"]
    assert np.all(z[t < 1.0] == 0.0)  # floating at the surface before
    assert z[t < 8.0][-1] > 0.1  # pushed down (z is down)
    assert np.all(np.diff(z[(t > 2.0) & (t < 8.0)]) >= 0.0)
    pushing = F_w[(t > 2.0) & (t < 8.0)]
    assert np.allclose(pushing, 40.0, atol=0.5)
    assert abs(log["T6"][(t > 2.0) & (t < 8.0)].mean() - 20.0) < 0.5
    pr = [s.pressure for s in rig.samples[PressureSample] if 7.0 < s.t < 8.0]
    assert pr and min(pr) > P_ATM + 0.08 * 1025 * 9.80665  # the pressure driver sees the depth


def test_bad_frames_are_counted_and_survived(plant, tmp_path):
    path = write_scenario(
        tmp_path,
        "bad-frames",
        sitl={
            "surface": True,
            "dvl": {"bad_frame_rate": 0.2},
            "gyro": {"bad_frame_rate": 0.1},
            "pressure": {"bad_frame_rate": 0.1},
        },
    )
    p = plant(path, 5.0)

    async def go():
        async with Rig(p) as rig:
            await rig.until(10.0)
            assert all(d.running for d in rig.sensors.values())
            return rig

    rig = run(go())
    for kind in ("dvl", "gyro"):
        st = rig.sensors[kind].stats
        assert st.frames_bad > 0 and st.frames_ok > 2 * st.frames_bad, (kind, st)
    assert rig.sensors["pressure"].stats.frames_bad + rig.sensors["pressure"].stats.timeouts > 0
    assert rig.rate(VelocitySample, 5.0, 10.0) > 4.0
    assert rig.rate(GyroSample, 5.0, 10.0) > 60.0
    assert any(s.t > 5.0 for s in rig.samples[PressureSample])  # still polling after bad replies


def test_faults_come_at_their_times_at_speedup_10(plant, tmp_path):
    path = write_scenario(
        tmp_path,
        "faults",
        faults=[
            {"t": 4.0, "kind": "dvl_dropout", "until": 7.0},
            {"t": 5.0, "kind": "pressure_garbage"},
            {"t": 6.0, "kind": "thruster_silent", "thrusters": [6]},
            {"t": 8.0, "kind": "can_bus_off"},
            {"t": 8.5, "kind": "gcs_loss"},
        ],
    )
    p = plant(path, 10.0)

    async def go():
        async with Rig(p) as rig:
            await rig.until(2.0)
            rig.thrusts = [5.0] * 8
            await rig.until(10.0)
            return rig

    rig = run(go())
    # rates hold in simulated time at 10x
    assert 6.0 <= rig.rate(VelocitySample, 1.0, 4.0) <= 10.0
    assert 70.0 <= rig.rate(GyroSample, 1.0, 9.0) <= 130.0
    faults = p.events("SITL-PLANT FAULT")
    on = {(f["kind"], f["on"]): f["t"] for f in faults}
    assert abs(on["dvl_dropout", True] - 4.0) < 0.02 and abs(on["dvl_dropout", False] - 7.0) < 0.02
    assert abs(on["pressure_garbage", True] - 5.0) < 0.02
    assert abs(on["can_bus_off", True] - 8.0) < 0.02 and abs(on["gcs_loss", True] - 8.5) < 0.02
    # DVL: nothing between 4 s and 7 s (+ latency), then back
    v = [s.t for s in rig.samples[VelocitySample]]
    assert not [t for t in v if 4.3 < t < 7.0] and max(v) > 7.5
    # pressure: no good reply after garbage started
    assert max(s.t for s in rig.samples[PressureSample]) < 5.3
    # thruster 6's ESC goes quiet at 6 s, the others at the bus-off (8 s)
    fresh = rig.fresh_log
    assert all(f[6] for t, f in fresh if 3.0 < t < 5.9) and not any(f[6] for t, f in fresh if 6.7 < t)
    assert all(f[0] for t, f in fresh if 3.0 < t < 7.9) and not any(f[0] for t, f in fresh if 8.7 < t)
    log = read_truth_log(p.ready["truth_log"])
    t = log["t"]
    assert np.allclose(log["T6"][(t > 3.0) & (t < 7.9)], 5.0, atol=0.1)  # silent ESC still obeys
    # bus-off: the commands stop, the ESCs time out (at 10x after ESC_TIMEOUT_FLOOR_REAL·10 = 1 s)
    assert np.all(log["T0"][t > 9.2] == 0.0)
    assert "can_bus_off" in log["faults"][-1] and "gcs_loss" in log["faults"][-1]


async def _stall(rig: Rig, p, real_s: float, *, daemon_too: bool) -> tuple[float, float]:
    """Stop the plant process for ``real_s`` real seconds (and the rig's commands with it when
    ``daemon_too``: a stall of the whole machine); the (simulated) times it stopped and went on."""
    rig.sending = not daemon_too
    t0 = rig.clock.now()
    os.kill(p.proc.pid, signal.SIGSTOP)
    try:
        if daemon_too:
            time.sleep(real_s)  # the rig's own loop stalls with it
        else:
            await asyncio.sleep(real_s)  # the rig goes on commanding
    finally:
        os.kill(p.proc.pid, signal.SIGCONT)
    t1 = rig.clock.now()
    await asyncio.sleep(0.002)
    rig.sending = True
    return t0, t1


def _truth_time(path: str) -> float:
    """The plant's own simulated time in its truth log's last complete row (s; -inf before one)."""
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        f.seek(max(0, f.tell() - 4096))
        lines = f.read().split(b"\n")
    for line in reversed(lines[:-1]):  # the last element is a row still being written, or b""
        with contextlib.suppress(ValueError):
            return float(line.split(b",", 1)[0])
    return -math.inf


async def _plant_reaches(p, t_sim: float, patience_real: float = 30.0) -> None:
    """Wait (commanding on) until the plant has integrated up to ``t_sim`` (s): on a loaded
    machine it runs behind the shared clock, and the rig's zero command at its exit would land
    inside a window judged on the plant's time (a loaded run failed so: thrust 0 from 6.0 s with
    the rig gone at 6.54 s on the clock)."""
    deadline = time.monotonic() + patience_real
    while _truth_time(p.ready["truth_log"]) < t_sim:
        assert time.monotonic() < deadline, f"the plant did not reach {t_sim} s in {patience_real} s real"
        await asyncio.sleep(0.05)


def _obeyed_through(log, t0: float, t1: float, thrust: float) -> np.ndarray:
    t = log["t"]
    during = (t > t0) & (t < t1 + 0.5)
    assert during.sum() >= 5, "the truth log has no rows over the stall"
    return np.abs(np.stack([log[f"T{i}"][during] for i in range(8)]) - thrust).max(axis=1)


def test_a_plant_that_stalls_alone_does_not_time_its_escs_out(plant, tmp_path):
    """The plant stops for 1.5 s simulated (0.15 s real at 10x) while commands keep coming. It
    then integrates the missed time in one go; the commands sent meanwhile count from when they
    reached the bus, so no ESC times out (it did: a soak at SCHED_FIFO lost both heave thrusters
    to a 61 ms stall of the plant, and the daemon surfaced)."""
    p = plant(write_scenario(tmp_path, "stall"), 10.0)

    async def go():
        async with Rig(p) as rig:
            await rig.until(2.0)
            rig.thrusts = [5.0] * 8
            await rig.until(4.0)
            stall = await _stall(rig, p, 0.15, daemon_too=False)
            await rig.until(stall[1] + 1.0)
            await _plant_reaches(p, stall[1] + 0.6)  # past the window judged, _obeyed_through
            return stall

    t0, t1 = run(go())
    assert t1 - t0 >= 1.4
    off = _obeyed_through(read_truth_log(p.ready["truth_log"]), t0, t1, 5.0)
    assert off.max() < 0.1, f"thrust left the command during the stall by {off} N"


def test_a_machine_stall_shorter_than_the_floor_does_not_time_the_escs_out(plant, tmp_path):
    """Plant and commands stop together for 0.6 s simulated (60 ms real at 10x), a hiccup of the
    machine seen at every 120 s of a soak: the ESCs' timeout (0.5 s simulated) has the sped-up
    clock's floor (1 s at 10x), so they keep the thrust the world would have kept."""
    p = plant(write_scenario(tmp_path, "hiccup"), 10.0)

    async def go():
        stalls = []
        async with Rig(p) as rig:
            await rig.until(2.0)
            rig.thrusts = [5.0] * 8
            await rig.until(4.0)
            for _ in range(3):  # a busy machine may stretch one past the floor's margin: try again
                stalls.append(await _stall(rig, p, 0.06, daemon_too=True))
                await rig.until(stalls[-1][1] + 1.5)
                await _plant_reaches(p, stalls[-1][1] + 0.6)
                if stalls[-1][1] - stalls[-1][0] <= 0.85:
                    break
            return stalls

    stalls = run(go())
    judged = [(t0, t1) for t0, t1 in stalls if 0.55 <= t1 - t0 <= 0.85]  # + a command period < 1 s
    assert judged, f"no stall of 0.55..0.85 s simulated in three tries: {stalls}"
    log = read_truth_log(p.ready["truth_log"])
    for t0, t1 in judged:
        off = _obeyed_through(log, t0, t1, 5.0)
        assert off.max() < 0.1, f"thrust left the command during the stall at {t0:.2f} s by {off} N"
