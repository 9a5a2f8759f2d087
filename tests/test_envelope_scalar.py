"""The limiter on floats (:func:`autopilot.control.envelope.limit`) gives the same numbers as the
array form it replaced (kept here as the reference): the same operations in the same order."""

import math

import numpy as np
import pytest

from autopilot.control.envelope import (
    TRACK_GAIN,
    Envelope,
    LimiterState,
    _towards,
    clamp_position,
    limit,
    limiter_start,
)
from autopilot.model.dynamics import vec4, wrap_angle


def _stop_speed_ref(d, a, dt):
    """_stop_speed on arrays."""
    d = np.maximum(d, 0.0)
    return a * (np.sqrt(dt * dt + 2.0 * d / a) - dt)


def limit_reference(env: Envelope, st: LimiterState, eta_req, eta_dot_req, dt: float, rest=None):
    """The limiter as it was written on arrays (the reference of the float form)."""
    vmax, amax = env._vmax, env._amax
    p, v = st.eta_r, st.eta_r_dot
    if not (math.isfinite(dt) and dt > 0):
        return st, p.copy(), v.copy(), np.zeros(4)
    req = clamp_position(env, eta_req, fallback=p)
    w = vec4(eta_dot_req, "eta_dot")
    w = np.clip(np.where(np.isfinite(w), w, 0.0), -vmax, vmax)
    # position error if the reference moved at the requested rate (ψ the short way round)
    e = req - (p + 0.5 * (v + w) * dt)
    e[3] = float(wrap_angle(e[3]))
    vb = _stop_speed_ref(np.abs(e), 0.5 * amax, dt)  # half: the request's own braking needs the rest
    corr = np.clip(TRACK_GAIN * e / dt, -vb, vb)
    v_des = w + corr
    if rest is not None:  # approach the rest point no faster than braking at max_accel allows
        r = clamp_position(env, rest, fallback=req)
        d = r - p
        d[3] = float(wrap_angle(d[3]))
        given = np.isfinite(np.asarray(rest, dtype=float).reshape(-1))
        cap = _stop_speed_ref(np.abs(d) - np.sign(d) * v * 0.5 * dt, amax, dt)
        # and monotonically: ahead of a slower request, wait for it rather than go back
        v_des = np.where(given & (d > 0), np.clip(v_des, 0.0, cap), v_des)
        v_des = np.where(given & (d < 0), np.clip(v_des, -cap, 0.0), v_des)
    v_new = np.clip(v_des, v - amax * dt, v + amax * dt)
    v_new = np.clip(v_new, -vmax, vmax)
    # depth: can still stop before either bound (D = margin − v·dt/2, see _stop_speed)
    up = _stop_speed_ref(env.max_depth - p[2] - 0.5 * v[2] * dt, amax[2], dt)
    down = _stop_speed_ref(p[2] - env.min_depth + 0.5 * v[2] * dt, amax[2], dt)
    v_new[2] = min(max(v_new[2], -down), up)
    # horizontal: |v| against the radial margin; blend towards straight braking if needed
    a_h = float(min(amax[0], amax[1]))
    s_max = float(_stop_speed_ref(env.radius - math.hypot(p[0], p[1]) - 0.5 * math.hypot(v[0], v[1]) * dt, a_h, dt))
    vh = v_new[:2]
    if math.hypot(vh[0], vh[1]) > s_max:
        sv = math.hypot(v[0], v[1])
        brake = v[:2] * max(0.0, 1.0 - a_h * dt / sv) if sv > 0 else np.zeros(2)
        v_new[:2] = _towards(brake, vh, s_max)
    p_new = p + 0.5 * (v + v_new) * dt
    p_new = clamp_position(env, p_new, fallback=p)  # rounding only: the invariant keeps it inside
    a = np.clip((v_new - v) / dt, -amax, amax)
    out = LimiterState(p_new, v_new)
    return out, p_new.copy(), v_new.copy(), a


ENVS = (Envelope(min_depth=-0.5, max_depth=10.0, radius=20.0), Envelope())


def _random_request(rng, st):
    """A request near the state, far from it, on the envelope's edge, or not finite."""
    kind = rng.integers(6)
    eta = st.eta_r + rng.normal(0.0, (0.05, 0.5, 5.0, 30.0)[kind % 4], 4)
    if kind == 4:
        eta[rng.integers(4)] = (math.nan, math.inf, -math.inf)[rng.integers(3)]
    if kind == 5:
        eta[:2] = rng.normal(0.0, 30.0, 2)
    eta_dot = rng.normal(0.0, (0.01, 0.3, 2.0)[rng.integers(3)], 4)
    if rng.random() < 0.1:
        eta_dot[rng.integers(4)] = math.nan
    rest = None
    if rng.random() < 0.6:
        rest = eta + rng.normal(0.0, 1.0, 4)
        if rng.random() < 0.3:
            rest[rng.integers(4)] = math.nan  # a sine: no rest point on that axis
    return eta, eta_dot, rest


@pytest.mark.parametrize("seed", range(6))
def test_the_float_limiter_equals_the_array_reference(seed):
    rng = np.random.default_rng(seed)
    env = ENVS[seed % 2]
    st = limiter_start(env, rng.normal(0.0, 5.0, 4))
    for k in range(400):
        eta, eta_dot, rest = _random_request(rng, st)
        dt = 0.1 if k % 7 else float(rng.uniform(0.001, 1.0))
        got = limit(env, st, eta, eta_dot, dt, rest)
        want = limit_reference(env, st, eta, eta_dot, dt, rest)
        for g, w in zip(got[1:], want[1:], strict=True):
            np.testing.assert_array_max_ulp(g, w, maxulp=0)
        st = got[0]
        assert isinstance(st, LimiterState) and st.eta_r.shape == (4,) and st.eta_r_dot.shape == (4,)


def test_the_float_limiter_equals_the_reference_near_the_radius():
    """Pushed outwards at the boundary: the braking blend (_towards) runs."""
    env = ENVS[0]
    st = LimiterState(np.array([19.9, 0.5, 1.0, 0.0]), np.array([0.35, 0.1, 0.0, 0.0]))
    for _ in range(50):
        got = limit(env, st, [40.0, 5.0, 1.0, 0.0], [0.4, 0.4, 0.0, 0.0], 0.1, [40.0, 5.0, 1.0, 0.0])
        want = limit_reference(env, st, [40.0, 5.0, 1.0, 0.0], [0.4, 0.4, 0.0, 0.0], 0.1, [40.0, 5.0, 1.0, 0.0])
        for g, w in zip(got[1:], want[1:], strict=True):
            np.testing.assert_array_max_ulp(g, w, maxulp=0)
        st = got[0]
    assert math.hypot(*st.eta_r[:2]) <= env.radius + 1e-9


def test_a_bad_dt_or_a_short_request_behaves_as_before():
    env = ENVS[0]
    st = limiter_start(env, [1.0, 2.0, 3.0, 0.0])
    out = limit(env, st, [1, 2, 3, 0], [0, 0, 0, 0], math.nan)
    assert out[0] is st and not out[3].any()
    with pytest.raises(ValueError, match="eta"):
        limit(env, st, [1, 2, 3], [0, 0, 0, 0], 0.1)
    with pytest.raises(ValueError, match="eta_dot"):
        limit(env, st, [1, 2, 3, 0], [0, 0, 0], 0.1)
