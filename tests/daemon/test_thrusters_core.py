"""The control core and its thrusters: limits from the curves, live re-allocation on a thruster
failure, the policy when DOFs are lost, and a recovered thruster rejoining."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.daemon.api import Setpoint
from autopilot.daemon.clock import ManualClock
from autopilot.daemon.core import Autopilot
from tests.daemon.fakes import FakeThrusters, World


def make(vehicle, thruster_options=None):
    world = World(vehicle)
    if thruster_options is not None:
        world.thrusters = FakeThrusters(lambda: world.t, thruster_options)
    clock = ManualClock(0.0)
    ap = Autopilot(vehicle, clock, world.sensors(), world.thrusters)

    def tick(n=1):
        for _ in range(n):
            world.step(0.1)
            clock.t = world.t
            ap.cycle()

    ap.tick = tick
    for _ in range(12):
        world.emit()
    tick(5)
    return ap, world


def hold_station(ap, world, z=0.5, settle=300):
    assert ap.request_arm("test").accepted, ap.prearm_failures(ap.clock(), ap.freshness(ap.clock()))
    ap.set_setpoint(Setpoint(x=0.0, y=0.0, z=z, yaw=0.0), "test")
    ap.tick(settle)


def test_a_curve_reverse_limit_below_the_allocators_is_caught_and_used(vehicle):
    ap, _ = make(vehicle, {"curves": {"max_forward_N": 50.0, "max_reverse_N": 30.0}})
    np.testing.assert_array_equal(ap.allocator.u_rev, [30.0] * 8)
    np.testing.assert_array_equal(ap.allocator.u_max, [50.0] * 8)
    texts = [e.text for e in ap.drain_events()]
    assert any("below allocation.thrust_limit" in t and "-30/+50 N" in t for t in texts), texts


def test_shipped_curves_agree_with_the_allocation_limit(vehicle):
    ap, _ = make(vehicle)
    assert not any("thrust_limit" in e.text for e in ap.drain_events())
    np.testing.assert_array_equal(ap.allocator.u_rev, [vehicle.allocation.thrust_limit] * 8)


def test_the_real_reverse_limit_saturates_and_reports(vehicle):
    ap, world = make(vehicle, {"curves": {"max_forward_N": 50.0, "max_reverse_N": 30.0}})
    hold_station(ap, world, z=0.5, settle=200)
    ap.set_setpoint(Setpoint(z=0.0), "test")  # up: heave thrusters in reverse
    peak = 0.0
    for _ in range(50):
        ap.tick()
        peak = min(peak, float(np.min(world.thrusters.commands[-1][6:8])))
    assert peak >= -30.0 - 1e-9


@pytest.mark.parametrize("dead", [0, 2, 6])  # surge, vectored, heave
def test_dead_thruster_is_taken_out_and_station_kept(vehicle, dead):
    ap, world = make(vehicle)
    hold_station(ap, world)
    ref = np.array([0.0, 0.0, 0.5])
    errs_before = []
    for _ in range(100):
        ap.tick()
        errs_before.append(np.abs(np.array(world.x[:3]) - ref))
    world.thrusters.dead = {dead}
    detected = None
    errs_after = []
    for k in range(300):
        ap.tick()
        if detected is None and dead + 1 in ap.snapshot().extra["thrusters_failed"]:
            detected = (k + 1) * 0.1
        errs_after.append(np.abs(np.array(world.x[:3]) - ref))
    snap = ap.snapshot()
    assert snap.armed and "thruster_failed" in snap.failsafes and "thruster_dof_lost" not in snap.failsafes
    assert detected is not None and detected <= 0.7  # status timeout 0.5 s + one cycle
    assert world.thrusters.commands[-1][dead] == 0.0
    assert np.max(errs_after) < 0.05  # m: still holding station
    assert any("re-allocated" in e.text for e in ap.drain_events())


def test_stuck_thruster_is_detected_by_its_rpm_and_compensated(vehicle):
    ap, world = make(vehicle)
    hold_station(ap, world)
    world.thrusters.stuck = {0: 25.0}  # surge thruster keeps pushing 25 N
    for _ in range(300):
        ap.tick()
    snap = ap.snapshot()
    assert snap.armed and 1 in snap.extra["thrusters_failed"]
    assert world.thrusters.commands[-1][0] == 0.0
    assert world.thrusters.commands[-1][1] == pytest.approx(-25.0, abs=2.0)  # the other one pushes back
    assert abs(world.x[0]) < 0.1


def test_losing_both_heave_thrusters_surfaces(vehicle):
    ap, world = make(vehicle)
    hold_station(ap, world, settle=100)
    world.thrusters.dead = {6, 7}
    ap.tick(10)
    snap = ap.snapshot()
    assert snap.extra["dofs_lost"] == ("heave",)
    assert "thruster_dof_lost" in snap.failsafes
    assert ap.safety.active["thruster_dof_lost"].action.value == "surface"


def test_losing_a_horizontal_dof_holds_depth_and_heading(vehicle):
    ap, world = make(vehicle)
    hold_station(ap, world, settle=100)
    world.thrusters.dead = {0, 1}
    ap.tick(300)
    snap = ap.snapshot()
    assert snap.armed and snap.extra["dofs_lost"] == ("surge",)
    assert ap.safety.active["thruster_dof_lost"].action.value == "hold"
    assert world.depth == pytest.approx(0.5, abs=0.03)


def test_a_recovered_thruster_rejoins_after_the_healthy_time(vehicle):
    ap, world = make(vehicle, {"curves": dict(vehicle.daemon.thrusters.options["curves"]), "rejoin_time_s": 2.0})
    hold_station(ap, world, settle=100)
    world.thrusters.stale = {4}
    ap.tick(10)
    assert 5 in ap.snapshot().extra["thrusters_failed"]
    world.thrusters.stale = set()
    ap.tick(15)  # 1.5 s healthy: not yet
    assert 5 in ap.snapshot().extra["thrusters_failed"]
    ap.tick(10)
    snap = ap.snapshot()
    assert snap.extra["thrusters_failed"] == () and "thruster_failed" not in snap.failsafes
    assert any("rejoined" in e.text for e in ap.drain_events())


def test_every_esc_silent_at_once_is_the_bus_not_eight_failures(vehicle):
    ap, world = make(vehicle)
    hold_station(ap, world, settle=50)
    world.thrusters.stale = set(range(8))
    ap.tick(8)
    snap = ap.snapshot()
    assert snap.extra["thrusters_failed"] == ()  # the allocation is not emptied
    assert "thruster_fault" in snap.failsafes and not snap.armed  # the bus failsafe (disarm) acts


def test_a_stuck_thruster_is_cancelled_by_the_others_in_the_cycle_it_is_taken_out(vehicle):
    """A stuck thruster keeps pushing after it leaves B: the others are allocated F minus what it
    reports (its rpm through its curve), so the delivered force is the commanded one at once, not
    after the integral has wound up against it; disarmed, every thruster is commanded zero."""
    ap, world = make(vehicle)
    hold_station(ap, world)
    world.thrusters.stuck = {0: 25.0}
    seen = 0
    for _ in range(100):
        ap.tick()
        snap = ap.snapshot()
        if 1 not in snap.extra["thrusters_failed"]:
            continue
        seen += 1
        pushed = world.thrusters.reported_thrusts()[0]
        assert seen < 20 or pushed == pytest.approx(25.0, abs=0.5)  # the fake's rpm spins up first
        assert snap.thrusts[0] == 0.0
        # surge row of B: u1 + u2; the commanded surge force is delivered (within u2's range)
        want = np.clip(snap.F[0] - pushed, -ap.allocator.u_rev[1], ap.allocator.u_max[1])
        assert snap.thrusts[1] == pytest.approx(want, abs=1e-6)
    assert seen > 50
    ap.request_disarm("test")
    ap.tick()
    assert not ap.snapshot().armed
    np.testing.assert_array_equal(world.thrusters.commands[-1], np.zeros(8))


def test_the_null_space_probe_runs_only_while_armed_and_moves_no_body_force(vehicle):
    from dataclasses import replace

    v = replace(vehicle, allocation=replace(vehicle.allocation, probe_N=3.0, probe_hz=2.5))
    ap, world = make(v)
    assert not np.any(ap._probe_u) and not np.any(world.thrusters.commands[-1])  # disarmed: zero thrust
    hold_station(ap, world, settle=50)
    B = ap.allocator.B
    flips = set()
    for _ in range(8):
        ap.tick()
        u = np.asarray(world.thrusters.commands[-1], float)
        p = ap._probe_u
        assert np.max(np.abs(p)) > 0.0
        flips.add(float(np.sign(p[0])))
        np.testing.assert_allclose(B @ u, B @ (u - p), atol=1e-9)  # the body force is the demand's
    assert flips == {-1.0, 1.0}
    world.thrusters.dead = {0}
    for _ in range(30):
        ap.tick()
    assert 1 in ap.snapshot().extra["thrusters_failed"]
    assert ap._probe_u[0] == 0.0 == ap._probe_u[1]  # the surge pair has no null space left
    assert np.any(ap._probe_u[2:])
