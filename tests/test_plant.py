"""The SITL truth model against the matrix form of the model, and RK4's accuracy."""

import math

import numpy as np
import pytest

from autopilot.model import J, body_acceleration
from sitl.plant import PlantCoeffs, advance, f


def test_component_form_matches_matrix_model(params):
    rng = np.random.default_rng(0)
    c = PlantCoeffs.from_params(params)
    for _ in range(50):
        x = rng.normal(size=8)
        F = rng.normal(scale=30, size=4)
        xd = np.array(f(tuple(x), tuple(F), c))
        np.testing.assert_allclose(xd[:4], J(x[3]) @ x[4:], atol=1e-12)
        np.testing.assert_allclose(xd[4:], body_acceleration(params, x[4:], F), rtol=1e-10, atol=1e-12)


def test_batch_matches_single(params):
    rng = np.random.default_rng(1)
    N = 5
    factors = rng.uniform(0.8, 1.2, size=(4, N))
    cb = PlantCoeffs.batch(params, factors)
    xb = tuple(rng.normal(size=N) * 0.2 for _ in range(8))
    F = (10.0, -5.0, 3.0, 1.0)
    out = advance(xb, F, cb, 0.0, 0.1, 10, (10, 10, 0, 0), 0.8, cos=np.cos, sin=np.sin)
    for j in range(N):
        cj = PlantCoeffs.from_params(params.scaled_drag(factors[:, j]))
        oj = advance(tuple(float(q[j]) for q in xb), F, cj, 0.0, 0.1, 10, (10, 10, 0, 0), 0.8)
        np.testing.assert_allclose([q[j] for q in out], oj, rtol=1e-12, atol=1e-14)


def test_rk4_converges_fourth_order(params):
    c = PlantCoeffs.from_params(params)
    x0 = (0.0, 0.0, 0.0, 0.3, 0.5, -0.3, 0.2, 0.4)
    F = (40.0, 20.0, -10.0, 5.0)
    ref = advance(x0, F, c, 0.0, 1.0, 1000, (10, 10, 0, 0), 0.8)
    errs = [np.max(np.abs(np.array(advance(x0, F, c, 0.0, 1.0, n, (10, 10, 0, 0), 0.8)) - ref))
            for n in (10, 20)]
    assert errs[0] < 1e-7
    assert errs[0] / errs[1] == pytest.approx(16, rel=0.3)


def test_terminal_velocity_balances_drag(params):
    # constant surge force: u settles where F = (k_u + k_u|u| u) u
    c = PlantCoeffs.from_params(params)
    x = (0.0,) * 8
    for k in range(600):
        x = advance(x, (50.0, 0, params.buoyancy, 0), c, k * 0.1, 0.1, 10)
    u = x[4]
    assert params.k_u * u + params.k_uu * u * u == pytest.approx(50.0, rel=1e-3)
    assert abs(x[6]) < 1e-9  # thrust cancelling buoyancy keeps heave still
    assert math.isclose(x[3], 0.0, abs_tol=1e-12)
