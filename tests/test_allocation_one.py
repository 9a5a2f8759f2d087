"""The allocator's one-force path (the daemon's cycle) gives the batch path's numbers exactly."""

import math

import numpy as np
import pytest

from autopilot.control.allocation import Allocator, cyclops_B

B_CYC = cyclops_B(0.58, math.radians(115.5))
ALLOCATORS = {
    "symmetric": Allocator(B_CYC, np.eye(8), 50.0),
    "curves": Allocator(B_CYC, np.eye(8), 50.0).limited([51.5] * 8, [39.9] * 8),
    "weighted": Allocator(B_CYC, np.diag([1, 2, 1, 1, 3, 1, 1, 2.0]), 50.0, 30.0),
    "one failed": Allocator(B_CYC, np.eye(8), 51.5, 39.9).without([2]),
    "heave lost": Allocator(B_CYC, np.eye(8), 51.5, 39.9).without([6, 7]),
}


def _forces(rng):
    for k in range(600):
        F = rng.normal(0.0, (1.0, 30.0, 200.0)[k % 3], 4)
        if k % 17 == 0:
            F[rng.integers(4)] = (math.nan, math.inf, -math.inf)[k % 3]
        if k % 23 == 0:
            F[:] = 0.0
        yield F


@pytest.mark.parametrize("name", sorted(ALLOCATORS))
def test_one_force_equals_the_batch_path(name):
    a = ALLOCATORS[name]
    rng = np.random.default_rng(7)
    for F in _forces(rng):
        one = a.allocate(F)
        batch = a.allocate(F[:, None])
        for field in ("u", "F", "F_lost", "scale"):
            got, want = getattr(one, field), getattr(batch, field)[..., 0]
            assert got.shape == want.shape and got.dtype == want.dtype
            np.testing.assert_array_equal(got, want, err_msg=f"{field} for F={F}")
        assert one.saturated == bool(batch.saturated[0]) and one.saturated.shape == ()


def test_one_force_does_not_touch_the_callers_array():
    a = ALLOCATORS["curves"]
    F = np.array([500.0, -300.0, 80.0, 40.0])
    res = a.allocate(F)
    res.u[:] = 0.0
    res.F_lost[:] = 0.0
    np.testing.assert_array_equal(F, [500.0, -300.0, 80.0, 40.0])
    assert bool(a.allocate(F).saturated)
