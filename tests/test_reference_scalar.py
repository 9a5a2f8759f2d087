"""The setpoint filter on floats gives the numbers of the array form it replaced (kept here)."""

import math

import numpy as np
import pytest

from autopilot.control.reference import FilterState, SetpointFilter
from autopilot.model.dynamics import vec4, wrap_angle


def step_reference(f: SetpointFilter, st: FilterState, target, dt: float):
    """SetpointFilter.step as it was written on arrays."""
    w = f._w
    y0 = st.eta_r - vec4(target, "t")
    y0[3] = wrap_angle(y0[3])
    v0 = st.eta_r_dot
    B = v0 + w * y0
    ex = np.exp(-w * dt)
    y = (y0 + B * dt) * ex
    v = (v0 - w * B * dt) * ex
    vmax = vec4(f.max_rate, "m")
    limited = np.abs(v) > vmax
    v = np.clip(v, -vmax, vmax)
    y = np.where(limited, y0 + 0.5 * (v0 + v) * dt, y)
    a = (v - v0) / dt if dt > 0 else np.zeros(4)
    eta_r = vec4(target, "t") + y
    eta_r[3] = wrap_angle(eta_r[3])
    return FilterState(eta_r, v), a


@pytest.mark.parametrize(
    "f", [SetpointFilter(), SetpointFilter(omega=(2.0, 0.3, 1.0, 5.0), max_rate=(0.1, 10.0, 0.05, 0.2))]
)
def test_the_float_filter_equals_the_array_reference(f):
    rng = np.random.default_rng(3)
    st = f.start(rng.normal(0.0, 3.0, 4))
    for k in range(1500):
        if k % 40 == 0:  # a new setpoint: far, near, across ±π in yaw
            target = st.eta_r + rng.normal(0.0, (0.01, 1.0, 20.0)[k % 3], 4)
            target[3] = wrap_angle(float(target[3]))
        dt = 0.1 if k % 9 else float(rng.choice([0.0, 1e-3, 0.35, 1.0]))
        got_st, got_a = f.step(st, target, dt)
        want_st, want_a = step_reference(f, st, target, dt)
        for g, w in ((got_st.eta_r, want_st.eta_r), (got_st.eta_r_dot, want_st.eta_r_dot), (got_a, want_a)):
            np.testing.assert_array_equal(g, w)
        st = got_st
    assert all(math.isfinite(q) for q in st.eta_r)
