"""The safety envelope: where the reference η_r may go, and how fast (pure: numpy only).

Two halves, used together by the daemon's reference (:mod:`autopilot.daemon.reference`):

* **checks** (:func:`check_box`, :func:`check_rate`, :func:`profile_span`) say, before a
  request is accepted, whether every reference it would produce stays inside the envelope, and
  if not, why (the reason goes back to the ground station);
* the **limiter** (:func:`limit`) is the last step before the controller: whatever reaches it,
  the reference η_r, η̇_r, η̈_r it returns is inside the envelope and within the rate and
  acceleration limits. It passes a feasible, consistent request through (to a few µm) and
  turns anything else into the nearest motion the vehicle can fly.

Frame and units as in eq (1): η = [x, y, z, ψ] north-east-down, m, m, m (z = depth), rad.
The envelope is depth z ∈ [min_depth, max_depth], horizontal √(x² + y²) ≤ radius, ψ free
(wrapped to [−π, π)), |η̇_r,i| ≤ max_rate_i, |η̈_r,i| ≤ max_accel_i.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.model.dynamics import vec4, wrap_angle

AXES = ("x", "y", "z", "yaw")
UNITS = ("m", "m", "m", "rad")
TRACK_GAIN = 0.5  # k·dt of the limiter's position correction: error × 0.5 per cycle, no overshoot
_TOL = 1e-9  # m: rounding allowance of the position checks


@dataclass(frozen=True)
class Envelope:
    """Depths m (z down), ``radius`` m from the origin of the local frame, ``max_rate`` per axis
    m/s, m/s, m/s, rad/s, ``max_accel`` m/s², m/s², m/s², rad/s²."""

    min_depth: float = -0.5
    max_depth: float = 100.0
    radius: float = 100.0
    max_rate: tuple = (0.4, 0.4, 0.3, 0.9)
    max_accel: tuple = (0.085, 0.10, 0.05, 0.27)
    _vmax: np.ndarray = field(init=False, repr=False, compare=False)
    _amax: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        for k in ("min_depth", "max_depth", "radius"):
            if not math.isfinite(getattr(self, k)):
                raise ValueError(f"envelope {k} must be finite, got {getattr(self, k)}")
        if not self.min_depth < self.max_depth:
            raise ValueError(f"envelope min_depth {self.min_depth:g} m must be < max_depth {self.max_depth:g} m")
        if not self.radius > 0:
            raise ValueError(f"envelope radius must be > 0 m, got {self.radius}")
        vmax, amax = vec4(self.max_rate, "max_rate"), vec4(self.max_accel, "max_accel")
        if not np.all(np.isfinite(vmax) & (vmax > 0)):
            raise ValueError(f"envelope max_rate must be 4 finite values > 0, got {self.max_rate}")
        if not np.all(np.isfinite(amax) & (amax > 0)):
            raise ValueError(f"envelope max_accel must be 4 finite values > 0, got {self.max_accel}")
        object.__setattr__(self, "_vmax", vmax)
        object.__setattr__(self, "_amax", amax)

    @property
    def vmax(self) -> np.ndarray:
        return self._vmax.copy()

    @property
    def amax(self) -> np.ndarray:
        return self._amax.copy()


# ---------------------------------------------------------------------------------- positions
def clamp_position(env: Envelope, eta, fallback=None) -> np.ndarray:
    """The point of the envelope nearest ``eta``: depth clipped, (x, y) moved radially onto the
    disc, ψ wrapped. A non-finite entry takes ``fallback``'s (default 0) before clamping."""
    p = vec4(eta, "eta")
    fb = (
        np.zeros(4)
        if fallback is None
        else np.nan_to_num(np.asarray(fallback, dtype=float), nan=0.0, posinf=0.0, neginf=0.0)
    )
    bad = ~np.isfinite(p)
    p[bad] = fb[bad]
    p[2] = min(max(p[2], env.min_depth), env.max_depth)
    r = math.hypot(p[0], p[1])
    if r > env.radius:
        p[:2] *= env.radius / r
    p[3] = float(wrap_angle(p[3]))
    return p


def contains(env: Envelope, eta, tol: float = _TOL) -> bool:
    """Whether the position part of ``eta`` is inside the envelope (ψ is free)."""
    p = np.asarray(eta, dtype=float)
    return bool(
        np.all(np.isfinite(p))
        and env.min_depth - tol <= p[2] <= env.max_depth + tol
        and math.hypot(p[0], p[1]) <= env.radius + tol
    )


def check_box(env: Envelope, lo, hi, what: str) -> str:
    """Reason why some reference with lo_i ≤ η_r,i ≤ hi_i would leave the envelope, or "".

    The disc is convex, so the box [lo, hi] is inside it iff its four (x, y) corners are.
    ``what`` names the request in the reason (e.g. "ramp end point").
    """
    lo, hi = vec4(lo, "lo"), vec4(hi, "hi")
    if not (np.all(np.isfinite(lo[:3])) and np.all(np.isfinite(hi[:3]))):
        return f"{what}: not finite"
    if lo[2] < env.min_depth - _TOL or hi[2] > env.max_depth + _TOL:
        z = lo[2] if lo[2] < env.min_depth - _TOL else hi[2]
        return f"{what}: depth {z:.4g} m outside the envelope [{env.min_depth:g}, {env.max_depth:g}] m"
    x = max(abs(lo[0]), abs(hi[0]))
    y = max(abs(lo[1]), abs(hi[1]))
    r = math.hypot(x, y)
    if r > env.radius + _TOL:
        return f"{what}: {r:.4g} m from the origin, outside the envelope radius {env.radius:g} m"
    return ""


def check_rate(env: Envelope, axis: int, rate: float, accel: float, what: str) -> str:
    """Reason why a peak rate |rate| or acceleration |accel| on ``axis`` exceeds the vehicle's
    limits, or ""."""
    u = UNITS[axis]
    if not abs(rate) <= env._vmax[axis]:
        return f"{what}: rate {abs(rate):.4g} {u}/s on {AXES[axis]} above the limit {env._vmax[axis]:g} {u}/s"
    if not abs(accel) <= env._amax[axis]:
        return (
            f"{what}: acceleration {abs(accel):.4g} {u}/s² on {AXES[axis]} above the limit {env._amax[axis]:g} {u}/s²"
        )
    return ""


def profile_span(kind: str, amplitude: float, rate: float, period: float, duration: float):
    """(lowest offset, highest offset, peak |rate|, peak |acceleration|) a profile adds to its
    axis: ramp ``rate``·τ for τ ≤ ``duration`` (0 = unbounded: ±inf), eq (35)'s sine
    A − A cos(2πτ/P) spans [0, 2A] with peak rate A·2π/P and acceleration A(2π/P)², a step
    moves by A (smoothed: no rate of its own)."""
    if kind == "ramp":
        end = rate * duration if duration > 0 else math.copysign(math.inf, rate) if rate else 0.0
        return min(0.0, end), max(0.0, end), abs(rate), 0.0
    if kind == "sine":
        w = 2.0 * math.pi / period
        return min(0.0, 2 * amplitude), max(0.0, 2 * amplitude), abs(amplitude) * w, abs(amplitude) * w * w
    if kind == "step":
        return min(0.0, amplitude), max(0.0, amplitude), 0.0, 0.0
    return 0.0, 0.0, 0.0, 0.0


def time_to_boundary(env: Envelope, axis: int, lo, hi, rate: float) -> float:
    """s until a ramp at ``rate`` on ``axis`` starting anywhere in the box [lo, hi] reaches the
    envelope's boundary (inf for ψ or a zero rate; ≤ 0 when it is there already)."""
    lo, hi = vec4(lo, "lo"), vec4(hi, "hi")
    if axis == 3 or rate == 0:
        return math.inf
    if axis == 2:
        return (env.max_depth - hi[2]) / rate if rate > 0 else (env.min_depth - lo[2]) / rate
    other = 1 - axis
    o = max(abs(lo[other]), abs(hi[other]))
    if o >= env.radius:
        return 0.0
    edge = math.sqrt(env.radius**2 - o * o)
    return (edge - hi[axis]) / rate if rate > 0 else (-edge - lo[axis]) / rate


# ---------------------------------------------------------------------------------- limiter
@dataclass(frozen=True)
class LimiterState:
    """The reference last given to the controller: η_r (m, rad) and η̇_r (m/s, rad/s)."""

    eta_r: np.ndarray
    eta_r_dot: np.ndarray


def limiter_start(env: Envelope, eta) -> LimiterState:
    """Start (or restart, on a hold) at the envelope point nearest ``eta``, at rest."""
    return LimiterState(clamp_position(env, eta), np.zeros(4))


def _stop_speed(d, a, dt):
    """Largest speed v ≥ 0 with v²/(2a) + v·dt ≤ d (0 when d ≤ 0): from it, braking at ``a``
    with the trapezoidal position update stops within d."""
    d = np.maximum(d, 0.0)
    return a * (np.sqrt(dt * dt + 2.0 * d / a) - dt)


def _clamp4(env: Envelope, q, fb) -> list:
    """:func:`clamp_position` on floats: ``q`` 4 floats (a non-finite entry takes the finite
    ``fb``'s), returns a list; the same operations in the same order (the same bits)."""
    p = [qi if math.isfinite(qi) else fi for qi, fi in zip(q, fb, strict=True)]
    p[2] = min(max(p[2], env.min_depth), env.max_depth)
    r = math.hypot(p[0], p[1])
    if r > env.radius:
        k = env.radius / r
        p[0] *= k
        p[1] *= k
    p[3] = wrap_angle(p[3])
    return p


def _stop1(d: float, a: float, dt: float) -> float:
    """:func:`_stop_speed` of one axis, on floats."""
    d = max(d, 0.0)
    return a * (math.sqrt(dt * dt + 2.0 * d / a) - dt)


def limit(env: Envelope, st: LimiterState, eta_req, eta_dot_req, dt: float, rest=None):
    """One cycle of the limiter: returns (new state, η_r, η̇_r, η̈_r).

    The request (η_req, η̇_req) is first made finite (a non-finite entry holds the last
    reference), clamped into the envelope and to the rate limits. The new rate is the
    requested one plus a correction that removes half the position error per cycle, bounded
    by the speed from which the correction can still stop at the request, and (where ``rest``,
    the point the request will come to rest at, is given and finite) by the speed from which it
    can still stop there at max_accel, so a request that brakes harder than the vehicle may is
    not overshot; then limited to |η̇_r − η̇_r,prev| ≤ max_accel·dt and |η̇_r| ≤ max_rate, and
    finally to what can still stop before the envelope's boundary at max_accel (depth: both
    bounds; horizontal: the speed |η̇_r,xy| against the radial margin, whatever the direction).
    Position advances with the trapezoidal rule, η̈_r = Δη̇_r/dt.

    Invariant (kept from :func:`limiter_start`): |v|²/(2a) + |v|·dt/2 ≤ distance to the boundary,
    so braking is always possible: η_r stays in the envelope and every limit holds.
    """
    vmax, amax = env._vmax, env._amax
    p, v = st.eta_r, st.eta_r_dot
    if not (math.isfinite(dt) and dt > 0):
        return st, p.copy(), v.copy(), np.zeros(4)
    # on floats, axis by axis: numpy's per-call overhead on 4-vectors was most of the cost (the
    # operations and their order are those of the array form; tests/test_envelope_scalar.py)
    V, A = vmax.tolist(), amax.tolist()
    P, Vp = p.tolist(), v.tolist()
    req = _clamp4(env, vec4(eta_req, "eta").tolist(), P)
    W = [
        min(max(q if math.isfinite(q) else 0.0, -m), m)
        for q, m in zip(vec4(eta_dot_req, "eta_dot").tolist(), V, strict=True)
    ]
    # position error if the reference moved at the requested rate (ψ the short way round)
    e = [req[i] - (P[i] + 0.5 * (Vp[i] + W[i]) * dt) for i in range(4)]
    e[3] = wrap_angle(e[3])
    v_des = []
    for i in range(4):
        vb = _stop1(abs(e[i]), 0.5 * A[i], dt)  # half: the request's own braking needs the rest
        v_des.append(W[i] + min(max(TRACK_GAIN * e[i] / dt, -vb), vb))
    if rest is not None:  # approach the rest point no faster than braking at max_accel allows
        rq = vec4(rest, "eta").tolist()
        r = _clamp4(env, rq, req)
        d = [r[i] - P[i] for i in range(4)]
        d[3] = wrap_angle(d[3])
        for i in range(4):
            if not math.isfinite(rq[i]):
                continue
            sgn = 1.0 if d[i] > 0 else -1.0 if d[i] < 0 else 0.0
            cap = _stop1(abs(d[i]) - sgn * Vp[i] * 0.5 * dt, A[i], dt)
            # and monotonically: ahead of a slower request, wait for it rather than go back
            if d[i] > 0:
                v_des[i] = min(max(v_des[i], 0.0), cap)
            elif d[i] < 0:
                v_des[i] = min(max(v_des[i], -cap), 0.0)
    vn = [min(max(v_des[i], Vp[i] - A[i] * dt), Vp[i] + A[i] * dt) for i in range(4)]
    vn = [min(max(vn[i], -V[i]), V[i]) for i in range(4)]
    # depth: can still stop before either bound (D = margin − v·dt/2, see _stop_speed)
    up = _stop1(env.max_depth - P[2] - 0.5 * Vp[2] * dt, A[2], dt)
    down = _stop1(P[2] - env.min_depth + 0.5 * Vp[2] * dt, A[2], dt)
    vn[2] = min(max(vn[2], -down), up)
    # horizontal: |v| against the radial margin; blend towards straight braking if needed
    a_h = min(A[0], A[1])
    s_max = _stop1(env.radius - math.hypot(P[0], P[1]) - 0.5 * math.hypot(Vp[0], Vp[1]) * dt, a_h, dt)
    if math.hypot(vn[0], vn[1]) > s_max:
        sv = math.hypot(Vp[0], Vp[1])
        brake = v[:2] * max(0.0, 1.0 - a_h * dt / sv) if sv > 0 else np.zeros(2)
        vn[0], vn[1] = _towards(brake, np.array(vn[:2]), s_max).tolist()
    p_new = _clamp4(env, [P[i] + 0.5 * (Vp[i] + vn[i]) * dt for i in range(4)], P)  # rounding only
    a = np.array([min(max((vn[i] - Vp[i]) / dt, -A[i]), A[i]) for i in range(4)])
    p_arr, v_arr = np.array(p_new), np.array(vn)
    out = LimiterState(p_arr, v_arr)
    return out, p_arr.copy(), v_arr.copy(), a


def _towards(b: np.ndarray, c: np.ndarray, s_max: float) -> np.ndarray:
    """The point of the segment b→c furthest towards c whose norm is ≤ s_max (b if none is:
    rounding only, b is feasible by the invariant)."""
    d = c - b
    qa, qb, qc = float(d @ d), float(2 * b @ d), float(b @ b - s_max * s_max)
    if qa <= 0 or qc > 0:
        return b.copy()
    lam = (-qb + math.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)
    return b + min(max(lam, 0.0), 1.0) * d
