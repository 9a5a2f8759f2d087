"""The null-space probe (autopilot.control.probe): no body force, inside the limits, none
where the active thrusters have no null space; and the results' thrust metric on the demand."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from autopilot.config import AllocationConfig
from autopilot.control.allocation import Allocator, cyclops_B
from autopilot.control.probe import NullProbe, null_directions
from autopilot.errors import AllocationError

B = cyclops_B(0.580, math.radians(115.5))
ACTIVE_SETS = [
    np.array([i not in off for i in range(8)]) for r in range(0, 4) for off in itertools.combinations(range(8), r)
]


def test_the_full_null_space_is_the_four_pair_directions():
    dirs = [V for _, V in null_directions(B)]
    V = np.vstack(dirs)
    assert V.shape == (4, 8)
    expected = [
        [1, -1, 0, 0, 0, 0, 0, 0],
        [0, 0, 1, 0, 1, 0, 0, 0],
        [0, 0, 0, 1, 0, 1, 0, 0],
        [0, 0, 0, 0, 0, 0, 1, -1],
    ]
    np.testing.assert_allclose(V, expected, atol=1e-12)


@pytest.mark.parametrize("active", ACTIVE_SETS, ids=lambda a: "".join("1" if x else "0" for x in a))
def test_no_body_force_and_none_on_failed_thrusters_for_every_active_set(active):
    probe = NullProbe(B, 4.0, 2.5, 0.1, active)
    for V in (V for _, V in probe.groups):
        np.testing.assert_allclose(B @ V.T, 0.0, atol=1e-12)
    rng = np.random.default_rng(int(active @ (1 << np.arange(8))))
    for k in range(12):
        u = rng.uniform(-30, 30, 8) * active
        out, p = probe.apply(u, k, 50.0, 40.0)
        assert np.max(np.abs(B @ p)) < 1e-9
        assert np.max(np.abs(B @ out - B @ u)) < 1e-9  # the body force is unchanged
        assert np.all(p[~active] == 0.0)


def test_every_thruster_in_a_null_direction_moves_and_the_square_wave_flips_every_half_period():
    probe = NullProbe(B, 3.0, 2.5, 0.1)  # half-period 2 samples
    assert probe.half == 2
    ps = [probe.apply(np.zeros(8), k, 50.0, 50.0)[1] for k in range(6)]
    for p in ps:
        np.testing.assert_allclose(np.abs(p), 3.0)
    np.testing.assert_array_equal(ps[0], ps[1])
    np.testing.assert_array_equal(ps[2], -ps[0])
    np.testing.assert_array_equal(ps[4], ps[0])


@pytest.mark.parametrize(
    "off, moving",
    [
        ((0,), [2, 3, 4, 5, 6, 7]),  # surge pair has no null space left: thruster 2 is not probed
        ((2,), [0, 1, 3, 5, 6, 7]),  # vectored four minus one: u4 + u6 only, thruster 5 stands
        ((0, 6), [2, 3, 4, 5]),
        ((0, 2, 3, 6), []),  # no null space at all: no probe
    ],
)
def test_no_probe_where_the_active_columns_have_no_null_space(off, moving):
    active = np.array([i not in off for i in range(8)])
    probe = NullProbe(B, 3.0, 2.5, 0.1).without(off)
    p = probe.apply(np.zeros(8), 0, 50.0, 50.0)[1]
    assert sorted(np.flatnonzero(p).tolist()) == moving
    assert probe.enabled == bool(moving)
    assert np.all(p[~active] == 0.0)


def test_the_probe_gives_way_at_the_asymmetric_limits_never_the_demand():
    fwd = np.full(8, 50.0)
    rev = np.array([39.9, 39.9, 45.0, 45.0, 45.0, 45.0, 30.0, 30.0])
    alloc = Allocator(B, u_max=fwd, u_rev=rev)
    probe = NullProbe(B, 5.0, 2.5, 0.1)
    for F in ([95.0, 0, 0, 0], [-70.0, 10.0, -58.0, 3.0], [0, 0, 0, 0], [20.0, -80.0, 40.0, -20.0]):
        res = alloc.allocate(np.array(F))
        for k in range(4):
            u, p = probe.apply(res.u, k, fwd, rev)
            assert np.all(u <= fwd + 1e-12) and np.all(u >= -rev - 1e-12)
            np.testing.assert_allclose(B @ u, res.F, atol=1e-9)
            np.testing.assert_allclose(u - p, res.u)  # the demand is never scaled
    # surge at its forward limit on both thrusters: no room for u1 − u2, the other groups still probe
    res = alloc.allocate(np.array([100.0, 0, 0, 0]))
    _, p = probe.apply(res.u, 0, fwd, rev)
    assert p[0] == p[1] == 0.0
    np.testing.assert_allclose(np.abs(p[2:]), 5.0)
    # half the room: the group's probe is scaled to it, together (its direction kept)
    u = np.array([47.5, 0, 0, 0, 0, 0, 0, 0])
    _, p = probe.apply(u, 0, fwd, rev)
    np.testing.assert_allclose(p[:2], [2.5, -2.5])


def test_zero_amplitude_or_a_non_finite_demand_adds_nothing():
    assert not NullProbe(B, 0.0, 2.5, 0.1).enabled
    u = np.full(8, np.nan)
    out, p = NullProbe(B, 3.0, 2.5, 0.1).apply(u, 0, 50.0, 50.0)
    assert np.all(p == 0.0) and np.all(np.isnan(out))


@pytest.mark.parametrize("kw", [{"amplitude_N": -1.0}, {"amplitude_N": math.nan}, {"freq_hz": 0.0}, {"period": 0.0}])
def test_bad_parameters_are_rejected(kw):
    args = {"amplitude_N": 1.0, "freq_hz": 2.5, "period": 0.1} | kw
    with pytest.raises(AllocationError):
        NullProbe(B, **args)


def test_the_config_key_validates_and_builds_the_probe():
    assert not AllocationConfig().probe(0.1).enabled  # off by default
    assert AllocationConfig(probe_N=3.0, probe_hz=2.5).probe(0.1).half == 2
    with pytest.raises(ValueError, match="probe_N"):
        AllocationConfig(probe_N=-1.0)
    with pytest.raises(ValueError, match="probe_hz"):
        AllocationConfig(probe_hz=0.0)


def test_results_thrust_metric_is_on_the_demand_with_the_probe_beside_it():
    from sitl.fullstack_results import Phase, phase_table

    t = np.arange(0.0, 10.0, 0.1)
    n = len(t)
    cyc = {"t": t}
    for a in ("x", "y", "z", "psi"):
        cyc[f"eta_r_{a}"] = np.zeros(n)
    for i in range(1, 9):
        cyc[f"thrust{i}"] = np.full(n, 2.0) + np.where(np.arange(n) % 2, 3.0, -3.0)
        cyc[f"probe{i}"] = np.where(np.arange(n) % 2, 3.0, -3.0)
    cyc["saturated"] = np.zeros(n)
    truth = {"t": t, "x": np.zeros(n), "y": np.zeros(n), "z": np.zeros(n), "psi": np.zeros(n)}
    for i in range(8):
        truth[f"T{i}"] = cyc[f"thrust{i + 1}"]
    (row,) = phase_table(cyc, truth, [Phase("ismc", 0.0, 10.0)])
    assert row["rms_thrust"] == pytest.approx(2.0)  # not sqrt(2² + 3²)
    assert row["rms_probe"] == pytest.approx(3.0)
