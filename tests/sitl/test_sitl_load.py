"""The SITL on a machine that cannot hold the speedup (issue 11, defect 6): the plant measures how
far behind the shared clock it runs and says so, keeps answering the polled Keller link while it
catches up, and exits when the orchestrator is gone; the orchestrator's watch turns a lagging
plant or a dead child into a reason, not into sensor failsafes."""

from __future__ import annotations

import asyncio
import json
import os
import signal
import subprocess
import sys
import textwrap
import time

import can
import pytest
from plant_harness import ROOT, write_scenario
from test_plant_process import Rig, run

from drivers.samples import PressureSample
from drivers.thrusters.dronecan import DroneCanThrusters
from sitl import fullstack
from sitl.esc_emulator import EscEmulator
from sitl.plant_process import LAG_LIMIT_REAL, LAG_WARN_REAL, LagMeter, PlantEsc


class FakeReal:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_lag_meter_reports_a_growing_lag_and_marks_the_speedup_not_held():
    said, real = [], FakeReal()
    m = LagMeter(10.0, say=lambda tag, p: said.append((tag, p)), clock_real=real)
    for k in range(100):  # keeping up: lag below one step
        real.t = k * 0.001
        m.observe(0.005, k * 0.01)
    assert said == [] and m.held and m.max_real == pytest.approx(0.0005)
    for k in range(100, 3000):  # the plant gets 0.5 real s per real s: the lag grows
        real.t = k * 0.001
        m.observe(10.0 * 0.5 * (k - 100) * 0.001, k * 0.01)
    assert said and all(tag == "SITL-PLANT LAG" for tag, _ in said)
    assert said[0][1]["lag_real_s"] > LAG_WARN_REAL and said[0][1]["held"]
    assert said[-1][1]["held"] is False and said[-1][1]["lag_real_s"] > LAG_LIMIT_REAL
    assert len(said) <= 4  # at most one report per real second
    s = m.summary()
    assert s["speedup_held"] is False and s["lag_max_real_s"] > 1.0 and s["behind_real_s"] > 2.0


def test_plant_esc_thrust_is_the_emulator_s_for_every_command():
    thr = DroneCanThrusters(
        "t",
        {
            "interface": "virtual",
            "channel": "x",
            "esc_indices": list(range(8)),
            "curves": {"max_forward_N": 50.0, "max_reverse_N": 50.0},
        },
    )
    curves = {e: thr.curves[i] for i, e in enumerate(thr.esc_indices)}
    with can.Bus(interface="virtual", channel="plant-esc-test") as bus:
        fast, ref = PlantEsc(bus, thr.esc_indices, curves), EscEmulator(bus, thr.esc_indices, curves)
        for raw in range(-8191, 8192, 37):
            for esc in (fast, ref):
                esc._esc[3].raw, esc._esc[3].t_cmd = raw, 0.0
            assert fast.thrust(3) == pytest.approx(ref.thrust(3), abs=1e-12), raw
            assert fast.thrust(3) == pytest.approx(ref.thrust(3), abs=1e-12), raw  # cached
            assert fast.command(3) == pytest.approx(ref.command(3), abs=1e-12), raw


def test_a_plant_that_cannot_hold_the_speedup_says_so_and_still_answers_the_keller(plant, tmp_path):
    # 300x needs 30,000 integration steps per real second: no machine here holds it
    p = plant(write_scenario(tmp_path, "too-fast"), 300.0)

    async def go():
        async with Rig(p) as rig:
            await asyncio.sleep(3.0)  # real seconds: the plant falls ever further behind
            return rig

    rig = run(go())
    lag = p.events("SITL-PLANT LAG")
    assert lag and lag[-1]["held"] is False, p.lines[-5:]
    assert lag[-1]["lag_real_s"] > LAG_LIMIT_REAL
    # its event loop still serves the sockets between slices of integration: polls are answered
    keller = rig.sensors["pressure"]
    assert len(rig.samples[PressureSample]) >= 5, keller.stats
    assert keller.stats.frames_ok > 3 * keller.stats.timeouts, keller.stats


def test_the_plant_exits_when_its_orchestrator_is_killed(tmp_path):
    scn = write_scenario(tmp_path, "orphan")
    ready = tmp_path / "ready.json"
    # an "orchestrator" that starts the plant with --parent and is then killed with SIGKILL
    code = textwrap.dedent(f"""
        import os, subprocess, sys, time
        subprocess.Popen([sys.executable, "-m", "sitl.plant_process", "--scenario", {scn!r}, "--ports", "auto",
                          "--can", "slcan-pty:{tmp_path / "slcan"}", "--ready-file", {str(ready)!r},
                          "--parent", str(os.getpid())], cwd={str(ROOT)!r}, stdout=subprocess.DEVNULL)
        time.sleep(600)
    """)
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env.pop("AUV_SITL_CAN", None)
    orch = subprocess.Popen([sys.executable, "-c", code], env=env)
    try:
        end = time.monotonic() + 60
        while not ready.exists() and time.monotonic() < end:
            time.sleep(0.1)
        assert ready.exists(), "the plant never became ready"
        pids = _pids_with(str(tmp_path / "slcan"))
        assert pids
        orch.kill()
        orch.wait(10)
        end = time.monotonic() + 30
        while _pids_with(str(tmp_path / "slcan")) and time.monotonic() < end:
            time.sleep(0.2)
        left = _pids_with(str(tmp_path / "slcan"))
    finally:
        orch.kill()
        for pid in _pids_with(str(tmp_path / "slcan")):
            os.kill(pid, signal.SIGKILL)
    assert not left, "the plant outlived its orchestrator"


def _pids_with(text: str) -> list[int]:
    out = subprocess.run(["pgrep", "-f", text], capture_output=True, text=True).stdout.split()
    return [int(p) for p in out if int(p) != os.getpid()]


def _proc(tmp_path, name: str, script: str) -> fullstack.Proc:
    return fullstack.Proc(name, [sys.executable, "-c", script], dict(os.environ), tmp_path / f"{name}.log")


def test_the_watch_stops_a_flight_whose_plant_exited(tmp_path):
    plant = _proc(tmp_path, "plant", "print('SITL-PLANT READY {}', flush=True)")
    daemon = _proc(tmp_path, "daemon", "import time; time.sleep(60)")
    try:
        plant.p.wait(30)
        w = fullstack.Watch(plant, daemon, 10.0, log=lambda m: None)
        with pytest.raises(fullstack.ChildExited, match="plant process exited"):
            w.check()
    finally:
        daemon.stop()
        plant.stop()


def test_the_watch_abandons_a_flight_when_the_plant_says_the_speedup_is_not_held(tmp_path):
    lag = {"t": 12.0, "lag_real_s": 0.2, "lag_sim_s": 2.0, "speedup": 10.0, "held": False}
    plant = _proc(
        tmp_path, "plant", f"import time; print('SITL-PLANT LAG ' + {json.dumps(lag)!r}, flush=True); time.sleep(60)"
    )
    logged: list[str] = []
    try:
        assert plant.wait_line("SITL-PLANT LAG", 30)
        w = fullstack.Watch(plant, None, 10.0, log=logged.append)
        with pytest.raises(fullstack.SpeedupNotHeld, match="speedup 10 not held.*200 ms behind"):
            w.check()
        assert any("NOT HELD" in m for m in logged)
        before_arming = fullstack.Watch(plant, None, 10.0, log=logged.append)
        before_arming.since = 20.0  # armed at 20 s: a lag at 12 s only delayed the arm
        before_arming.check()
        fullstack.Watch(plant, None, 10.0, log=logged.append, tolerate_lag=True).check()  # hand-flown: reported
    finally:
        plant.stop()


def test_a_speedup_not_held_is_flown_again_at_half_of_it(monkeypatch, tmp_path):
    flown = []

    def fake_run_once(scn, arg, vehicle, speedup, run_dir, log):
        flown.append(speedup)
        if speedup > 3:
            raise fullstack.SpeedupNotHeld(speedup, "the plant ran 150 ms behind real time", 0.15)
        return {"ok": True}

    monkeypatch.setattr(fullstack, "run_once", fake_run_once)
    reductions: list[dict] = []
    run, speedup = fullstack.fly_reducing(None, "x", None, 10.0, tmp_path, lambda m: None, reductions)
    assert run == {"ok": True} and speedup == 2.5 and flown == [10.0, 5.0, 2.5]
    assert [(r["from"], r["to"]) for r in reductions] == [(10.0, 5.0), (5.0, 2.5)]
    # real time not held on a busy machine: flown slower than real time, down to the floor
    flown.clear()
    monkeypatch.setattr(
        fullstack,
        "run_once",
        lambda scn, arg, vehicle, speedup, run_dir, log: (
            flown.append(speedup) or {"ok": speedup}
            if speedup < 1.0
            else (_ for _ in ()).throw(fullstack.SpeedupNotHeld(speedup, "115 ms behind"))
        ),
    )
    assert fullstack.fly_reducing(None, "x", None, 1.0, tmp_path, lambda m: None, []) == ({"ok": 0.5}, 0.5)
    monkeypatch.setattr(fullstack, "run_once", lambda *a: (_ for _ in ()).throw(fullstack.SpeedupNotHeld(1.0, "never")))
    reductions = []
    with pytest.raises(fullstack.SpeedupNotHeld):  # nothing below the floor to reduce to
        fullstack.fly_reducing(None, "x", None, 1.0, tmp_path, lambda m: None, reductions)
    assert [r["to"] for r in reductions] == [0.5, fullstack.MIN_REDUCED_SPEEDUP] == [0.5, 0.25]
    with pytest.raises(fullstack.SpeedupNotHeld):  # a requested speedup at the floor is not reduced
        fullstack.fly_reducing(None, "x", None, 0.25, tmp_path, lambda m: None, [])
    reductions = []
    with pytest.raises(fullstack.SpeedupNotHeld):  # two reductions, then the reason, not ever slower
        fullstack.fly_reducing(None, "x", None, 40.0, tmp_path, lambda m: None, reductions)
    assert [r["to"] for r in reductions] == [20.0, 10.0]


def test_overruns_before_the_first_fault_are_the_machine_s():
    import numpy as np

    cyc = {"t": np.array([0.0, 10.0, 20.0, 30.0, 40.0]), "overruns": np.array([0, 0, 1, 1, 9])}
    assert fullstack.overruns_before(cyc, 30.0) == 1
    assert fullstack.overruns_before(cyc, None) == 9
    cyc = {"t": np.array([-5.0, -1.0, 0.0, 10.0, 20.0]), "overruns": np.array([0, 12, 12, 12, 13])}
    assert fullstack.overruns_before(cyc, 30.0, since=0.5) == 1  # the 12 of the start-up fly nothing


@pytest.mark.parametrize(
    "speedup, age, stale", [(10.0, 4.5, False), (10.0, 5.5, True), (1.0, 1.1, True), (1.0, 0.9, False)]
)
def test_the_stale_floor_holds_on_sped_up_clocks_only(vehicle, speedup, age, stale):
    """At 10x the shortest sensor timeout is STALE_FLOOR_REAL = 0.5 real s (5 s simulated): one
    unanswered Keller poll costs its driver 0.4 real s, and a loaded machine's scheduler delays
    bytes by more than 0.1 real s, the old floor (one 1 s timeout at 10x). On the vehicle (1x)
    the configured timeout (1 s here) rules."""
    from types import SimpleNamespace

    from autopilot.daemon.clock import ManualClock
    from autopilot.daemon.core import Autopilot
    from tests.daemon.fakes import World

    world = World(vehicle)
    clock = ManualClock(0.0)
    clock.speedup = speedup
    sensors = world.sensors()
    sensors["pressure"].options = SimpleNamespace(timeout=1.0)
    ap = Autopilot(vehicle, clock, sensors, world.thrusters)
    world.emit()
    clock.t = world.t + age
    assert ap.freshness(clock.t)["pressure"] is (not stale)


def test_a_lag_before_the_scenario_starts_is_reported_but_flies_nothing():
    said, real = [], FakeReal()
    m = LagMeter(10.0, say=lambda tag, p: said.append(p), clock_real=real)
    real.t = 1.0
    m.observe(2.0, -5.0)  # 0.2 real s behind while the daemon starts up (clock at -3 s)
    assert said and m.held
    real.t = 3.0
    m.observe(2.0, -1.0)  # the same lag once the clock passed t = 0
    assert not m.held


def test_below_1x_the_lag_limit_is_a_share_of_the_simulated_timeouts():
    """A qemu guest runs the SITL slower than real time: there 0.4 real s of lag is 0.05 s
    simulated at 0.125x, a quarter of the gyro's timeout, and not yet a speedup not held."""
    said, real = [], FakeReal()
    m = LagMeter(0.125, say=lambda tag, p: said.append(p), clock_real=real)
    m.observe(0.3 * 0.125, 0.0)  # 0.3 real s behind
    assert m.held and said[-1]["held"]
    real.t = 2.0
    m.observe(0.5 * 0.125, 1.0)  # 0.5 real s behind
    assert not m.held and not said[-1]["held"]


def test_the_daemon_is_told_the_plant_s_thruster_spin_up(tmp_path):
    """The scenario's sitl.escs.spinup_tau_s reaches the daemon as control.thruster_tau_s (the
    sampled-loop check's thruster lag) and as the slowest spin-up its thruster health accepts;
    instant thrusters (0) leave the file's values. It was not passed at all."""
    import yaml

    from autopilot.config import load_vehicle

    ready = {"daemon_options": {"thrusters": {"channel": "x"}}}
    data = yaml.safe_load(fullstack.daemon_config(tmp_path, ready, 14551, 0.05).read_text())
    assert data["control"]["thruster_tau_s"] == 0.05
    assert data["daemon"]["thrusters"]["options"]["rpm_tau_s"] == pytest.approx(0.1)
    assert load_vehicle(tmp_path / "daemon.yaml").control.thruster_tau_s == 0.05
    plain = yaml.safe_load(fullstack.daemon_config(tmp_path, ready, 14551).read_text())
    assert "thruster_tau_s" not in plain["control"] and "rpm_tau_s" not in plain["daemon"]["thrusters"]["options"]


def test_a_soak_can_schedule_the_daemon_as_the_vehicle_does(tmp_path):
    """``auv-sitl soak --realtime 20`` gives the daemon the vehicle file's SCHED_FIFO priority (the
    SITL file's is 0), and the report says how the daemon really ran, from its own log."""
    import yaml

    from autopilot.config import load_vehicle
    from sitl import cli
    from sitl.soak import daemon_scheduling

    ready = {"daemon_options": {"thrusters": {"channel": "x"}}}
    fullstack.daemon_config(tmp_path, ready, 14551, realtime_priority=20)
    assert load_vehicle(tmp_path / "daemon.yaml").daemon.realtime.priority == 20
    plain = yaml.safe_load(fullstack.daemon_config(tmp_path, ready, 14551).read_text())
    assert plain["daemon"]["realtime"]["priority"] == 0
    assert cli.build_parser().parse_args(["soak", "--realtime", "20"]).realtime == 20
    with pytest.raises(SystemExit):
        cli.build_parser().parse_args(["soak", "--realtime", "100"])
    log = tmp_path / "daemon.log"
    log.write_text("x INFO real-time scheduling: SCHED_FIFO priority 20 (CAP_SYS_NICE)\n")
    assert daemon_scheduling(log) == "SCHED_FIFO priority 20 (CAP_SYS_NICE)"
    log.write_text("x WARNING cannot set SCHED_FIFO priority 20: not permitted: no CAP_SYS_NICE\n")
    assert daemon_scheduling(log).startswith("normal: SCHED_FIFO priority 20: not permitted")
    assert daemon_scheduling(tmp_path / "none.log").startswith("unknown")


def test_an_aborted_attempt_s_failsafes_are_reported_apart_from_the_flight_s(monkeypatch, tmp_path):
    """Flown again at a lower speedup in the same directory, the flight read the aborted attempt's
    cycle log with its own and counted its failsafes as spurious: the aborted attempt's files are
    moved aside and its failsafes reported with its reduction."""
    import types

    header = "t,armed,failsafe\n"
    attempts = []

    def fake_run_once(scn, arg, vehicle, speedup, run_dir, log):
        attempts.append(speedup)
        (run_dir / "log").mkdir(parents=True, exist_ok=True)
        rows = "1.0,1,\n2.0,1,dvl_stale\n" if speedup > 5 else "1.0,1,\n2.0,1,\n"
        (run_dir / "log" / f"cycles-{len(attempts)}.csv").write_text(header + rows)
        if speedup > 5:
            raise fullstack.SpeedupNotHeld(speedup, "the plant ran 150 ms behind real time", 0.15)
        cyc = fullstack.read_cycle_log(run_dir / "log")
        return {"spurious_failsafes": fullstack.spurious_failsafes(cyc, None)}

    monkeypatch.setattr(fullstack, "run_once", fake_run_once)
    reductions: list[dict] = []
    scn = types.SimpleNamespace(faults=())
    run, speedup = fullstack.fly_reducing(scn, "x", None, 10.0, tmp_path, lambda m: None, reductions)
    assert speedup == 5.0 and run["spurious_failsafes"] == []
    assert reductions[0]["spurious_failsafes"] == [{"t": 2.0, "failsafe": "dvl_stale"}]
    assert (tmp_path / "aborted" / "1-speedup-10" / "log" / "cycles-1.csv").is_file()
