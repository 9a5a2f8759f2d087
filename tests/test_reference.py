"""Reference generators and setpoint smoothing."""

import numpy as np
import pytest

from autopilot.control.reference import RaisedCosine, Ramp, SetpointFilter, Step


def test_eq34_and_35():
    r34 = RaisedCosine(axis=2, amplitude=1 / 20, period=100)
    assert r34(0)[0][2] == pytest.approx(0)
    assert r34(50)[0][2] == pytest.approx(0.1)
    r35 = RaisedCosine(axis=2, amplitude=1 / 2, period=100)
    assert r35(50)[0][2] == pytest.approx(1.0)
    # derivatives are the analytic ones: check against finite differences
    h = 1e-4
    for t in (3.0, 27.0, 61.0):
        assert r35(t)[1][2] == pytest.approx((r35(t + h)[0][2] - r35(t - h)[0][2]) / (2 * h), rel=1e-6)
        assert r35(t)[2][2] == pytest.approx((r35(t + h)[1][2] - r35(t - h)[1][2]) / (2 * h), rel=1e-6)


def test_ramp_and_step():
    r = Ramp(rate=(0.1, 0.01, 0, 0))
    np.testing.assert_allclose(r(20.0)[0], [2.0, 0.2, 0, 0])
    np.testing.assert_allclose(r(5.0)[1], [0.1, 0.01, 0, 0])
    s = Step(value=(0, 0, 1, 0), t0=2.0)
    assert s(1.9)[0][2] == 0 and s(2.0)[0][2] == 1


def test_filter_smooths_a_step_without_spikes():
    f = SetpointFilter(omega=(0.5,) * 4, max_rate=(10.0,) * 4)
    st = f.start(np.zeros(4))
    target = np.array([0, 0, 1.0, 0])
    zs, vs, accs = [], [], []
    for _ in range(300):
        st, a = f.step(st, target, 0.1)
        zs.append(st.eta_r[2])
        vs.append(st.eta_r_dot[2])
        accs.append(a[2])
    zs, vs = np.array(zs), np.array(vs)
    assert zs[-1] == pytest.approx(1.0, abs=1e-3)
    assert np.all(np.diff(zs) >= -1e-12)  # critically damped: no overshoot
    assert zs.max() <= 1.0 + 1e-9
    assert max(np.abs(accs)) <= 0.5**2 * 1.0 + 1e-6  # |η̈_r| ≤ ω²·step
    assert vs.max() < 0.2


def test_filter_rate_limit_and_yaw_wrap():
    f = SetpointFilter(omega=(2.0,) * 4, max_rate=(0.1, 0.1, 0.1, 0.1))
    st = f.start(np.array([0, 0, 0, np.pi - 0.05]))
    st, _ = f.step(st, np.array([5.0, 0, 0, -np.pi + 0.05]), 0.1)
    assert abs(st.eta_r_dot[0]) <= 0.1 + 1e-12
    assert st.eta_r_dot[3] > 0  # short way: through ±π
    for _ in range(100):
        st, _ = f.step(st, np.array([5.0, 0, 0, -np.pi + 0.05]), 0.1)
    assert abs(np.angle(np.exp(1j * (st.eta_r[3] - (-np.pi + 0.05))))) < 1e-3
