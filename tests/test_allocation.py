"""Thrust allocation eqs (31)-(33) and desaturation."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.control.allocation import Allocator, cyclops_B
from autopilot.errors import AllocationError

force = st.floats(-500, 500, allow_nan=False)
F4 = st.tuples(force, force, force, st.floats(-200, 200, allow_nan=False)).map(np.array)


@pytest.fixture(scope="module")
def alloc():
    return Allocator(cyclops_B(0.58, math.radians(115.5)), np.eye(8), 50.0)


def test_B_first_row_is_corrected(alloc):
    np.testing.assert_array_equal(alloc.B[0], [1, 1, 0, 0, 0, 0, 0, 0])
    assert alloc.B[3, 2] == pytest.approx(0.58 * math.sin(math.radians(115.5)))


def test_pseudo_inverse_is_right_inverse(alloc):
    np.testing.assert_allclose(alloc.B @ alloc.B_pinv, np.eye(4), atol=1e-12)


def test_weighted_pseudo_inverse_minimises_weighted_energy():
    B = cyclops_B(0.58, math.radians(115.5))
    W = np.diag([1, 2, 1, 3, 1, 1, 4, 1.0])
    a = Allocator(B, W, 50.0)
    np.testing.assert_allclose(B @ a.B_pinv, np.eye(4), atol=1e-12)
    F = np.array([20.0, 10.0, -15.0, 3.0])
    u = a.B_pinv @ F
    # any other solution u + n with B n = 0 costs more: ½ uᵀWu is minimal
    null = np.linalg.svd(B)[2][4:]
    for n in null:
        for eps in (1e-2, -1e-2):
            v = u + eps * n
            assert v @ W @ v > u @ W @ u


def test_groups_follow_B_structure(alloc):
    groups = sorted((tuple(ax), tuple(th)) for ax, th in alloc.groups)
    assert groups == [((0,), (0, 1)), ((1, 3), (2, 3, 4, 5)), ((2,), (6, 7))]


@given(F4)
def test_never_above_limit_and_direction_kept(alloc, F):
    res = alloc.allocate(F)
    assert np.all(np.abs(res.u) <= 50.0 + 1e-9)
    np.testing.assert_allclose(res.F, alloc.B @ res.u, atol=1e-9)
    for gi, (axes, _) in enumerate(alloc.groups):
        # within a group the delivered force is the commanded one scaled by 0 < k ≤ 1
        np.testing.assert_allclose(res.F[axes], res.scale[gi] * F[axes], atol=1e-7)
        assert 0 < res.scale[gi] <= 1
    assert bool(res.saturated) == bool(np.any(res.scale < 1))


def test_unsaturated_is_exact(alloc):
    F = np.array([30.0, 20.0, -40.0, 5.0])
    res = alloc.allocate(F)
    assert not res.saturated
    np.testing.assert_allclose(res.F, F, atol=1e-9)
    np.testing.assert_allclose(res.F_lost, 0, atol=1e-9)


def test_surge_saturation_does_not_steal_heave(alloc):
    res = alloc.allocate(np.array([400.0, 0.0, 30.0, 0.0]))
    assert res.saturated
    assert res.F[0] == pytest.approx(100.0)  # two surge thrusters at 50 N
    assert res.F[2] == pytest.approx(30.0)
    assert res.F_lost[0] == pytest.approx(300.0)


def test_non_finite_force_gives_zero_thrust(alloc):
    res = alloc.allocate(np.array([np.nan, 1.0, 2.0, 3.0]))
    np.testing.assert_array_equal(res.u, 0.0)
    assert res.saturated


def test_batch_matches_single(alloc):
    rng = np.random.default_rng(3)
    F = rng.normal(scale=150, size=(4, 20))
    res = alloc.allocate(F)
    for j in range(20):
        np.testing.assert_allclose(res.u[:, j], alloc.allocate(F[:, j]).u)


def test_singular_configuration_rejected():
    B = cyclops_B(0.58, math.radians(115.5))
    B[3] = 0.0
    with pytest.raises(AllocationError, match="singular"):
        Allocator(B)
