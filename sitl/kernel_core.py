"""The compiled simulation kernel's pieces: layout of its arrays, small maths, eq (1)'s derivative
and the RK4 step of one lane of a work array. The loop that runs plant (eq 1, RK4) + PD+NC / SMC /
ISMC + allocation (eqs 31-33) + bumpless mode switching over time is :mod:`sitl.kernel_batch`.

This is the same arithmetic as the numpy reference (:mod:`sitl.montecarlo`, :mod:`sitl.study`
on :mod:`autopilot.control` and :mod:`sitl.batch_plant`), re-expressed for numba: no objects, no
allocation inside the time loop, every per-axis quantity a scalar or a 4-element work array.
``tests/test_kernel.py`` checks it against the reference to 1e-9. Without numba the functions
are plain Python (slow, used only by the agreement tests); callers use :mod:`sitl.kernel`.

Rewrites that make it fast (all agree with the reference to rounding):
- cos ψ and sin ψ at the RK4 stages and steps: the angle moves by δ with |δ| = |h r| ≲ 10⁻²,
  so cos(ψ+δ) = cos ψ cos δ − sin ψ sin δ with cos δ, sin δ by their Taylor series to δ⁷
  (truncation < 10⁻¹⁸); one cos/sin pair per controller sample instead of forty, shared with
  the controller when the measured heading is the truth (no heading noise; any delay);
- the wave sin(ω t + φ) at t, t + h/2, t + h: rotated by the constant angle ω h/2, from
  sin(ω t + φ) by the sum formula on a table of sin, cos(ω t_k) shared by every vehicle;
- the RK4 step works on a flat work array (W_* rows, :func:`rk4_lane`), so that
  :mod:`sitl.kernel_batch` runs it as one SIMD loop over a block of vehicles.

The inputs, in the order of the tuple P that :func:`sitl.kernel.pack` builds (float64 unless said):
- ``mass`` (4,) M's diagonal; ``nom_lin``, ``nom_quad`` (4,) the controller's drag model;
- ``klin``, ``kquad`` (n, 4) each vehicle's true drag; ``g_w`` net buoyancy (N);
- ``gains`` (n, NG, 4) rows G_* below, per vehicle (a sweep runs many gain sets in one call);
- ``sched_k``, ``sched_mode`` (int64, E) mode switches: at sample sched_k[i] engage sched_mode[i];
- allocation: ``Bp`` (8, 4) B†, ``B`` (4, 8), ``grp`` (int64, 8) each thruster's group,
  ``u_lim`` (2, 8) each thruster's forward limit and reverse magnitude (N);
- references (K, 4): ``r_c``, ``rd_c``, ``rdd_c`` what the controller is given at sample k,
  ``r_t`` the true reference at t = kT (errors are scored on it); ``win`` (bool, K) scoring window;
- ``noise`` (n, K, 8) measurement noise on [η, ν] (already scaled; shape (n, 0, 8) when none);
  ``rand`` (n, K, 4) the held random force (shape (n, 0, 4) when none); ``d_const`` (4,);
- ``a_sin`` (4,), ``omega`` rad/s, ``phase`` (n,) the wave; ``wave_t`` (K, 2) sin, cos of ω kT;
- ``x0`` (4,) the start pose; outputs ``stats`` (n, NS) and ``trace`` (n_rec, K, NT).

Thruster dynamics (sitl.thruster_model): with ``thr_tau`` > 0 each thruster settles to
:func:`thruster_steady` of its command (``thr_lim`` (3, 8): forward, reverse limits, dead band)
with a first-order spin-up lag; the lag is linear and shared, so the delivered body force
``F_del`` (4,) is lagged per RK4 step, holding its exact mean over the step. ``thr_tau`` = 0:
ideal thrusters.
"""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np

# ------------------------------------------------------------------------- layout constants
G_KX, G_KV = 0, 1  # PD+NC
G_LAM, G_SMC_KSW, G_SMC_OMEGA = 2, 3, 4  # SMC
G_KP, G_KI, G_KD, G_ISMC_KSW, G_ISMC_OMEGA = 5, 6, 7, 8, 9  # ISMC
G_FLAGS = 10  # [s_limit, smc uses sign, ismc uses sign, 0]
NG = 11

S_E2, S_F2, S_U2, S_SAT, S_MAXERR, S_NWIN, S_FINITE = 0, 4, 8, 9, 10, 11, 12
NS = 13

T_ETA, T_NU, T_REF, T_F, T_FD, T_U, T_S, T_SAT, T_MODE = 0, 4, 8, 12, 16, 20, 28, 32, 33
NT = 34

STANDBY, PD, SMC, ISMC = 0, 1, 2, 3  # autopilot.control.modes.Mode
SMALL = 0.05  # rad: below this a rotation's cos, sin come from Taylor series (cos_sin_shift)

# ------------------------------------------------------------------------- numba, cached
try:
    import numba
except ImportError:  # the numpy reference path is used instead (sitl.kernel.available() is False)
    numba = None


def _cache_dir_ok() -> bool:
    """numba caches next to this file (__pycache__) or in NUMBA_CACHE_DIR. When neither is
    writable (a read-only install), point it at a per-user directory under the temp dir."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    here = os.path.join(os.path.dirname(os.path.abspath(__file__)), "__pycache__")
    try:
        os.makedirs(here, exist_ok=True)
        if os.access(here, os.W_OK):
            return True
    except OSError:
        pass
    alt = os.path.join(tempfile.gettempdir(), f"auv-sitl-numba-{os.getuid() if hasattr(os, 'getuid') else 0}")
    try:
        os.makedirs(alt, mode=0o700, exist_ok=True)
    except OSError:
        return False
    if numba is not None:
        numba.config.CACHE_DIR = alt
    os.environ["NUMBA_CACHE_DIR"] = alt
    return os.access(alt, os.W_OK)


CACHED = False
FAST = {"contract", "nsz", "arcp"}  # FMA and reciprocal; never nnan/ninf: divergence must stay visible
if numba is not None:
    CACHED = _cache_dir_ok()

    def jit(fn):
        return numba.njit(cache=CACHED, error_model="numpy", nogil=True, fastmath=FAST)(fn)

    def jit_inline(fn):  # inlined into each caller by numba itself (LLVM would not: too large)
        return numba.njit(cache=CACHED, error_model="numpy", nogil=True, fastmath=FAST, inline="always")(fn)

    def jit_parallel(fn):
        return numba.njit(cache=CACHED, error_model="numpy", nogil=True, parallel=True, fastmath=FAST)(fn)

    prange = numba.prange
else:  # pragma: no cover - exercised where numba is absent

    def jit(fn):
        return fn

    jit_parallel = jit_inline = jit
    prange = range


# ------------------------------------------------------------------------- small pieces
@jit
def wrap(a):
    """[−π, π), as autopilot.model.dynamics.wrap_angle (Python's floored %). When a + π is
    already in [0, 2π) the % returns it unchanged, so the same result without the division."""
    y = a + math.pi
    if 0.0 <= y < 2.0 * math.pi:
        return y - math.pi
    return y % (2.0 * math.pi) - math.pi


@jit
def sgn(x):
    if x > 0.0:
        return 1.0
    if x < 0.0:
        return -1.0
    if x == 0.0:
        return 0.0
    return x  # NaN


@jit_inline
def taylor_shift(c, s, d):
    """cos(ψ+δ), sin(ψ+δ) from c = cos ψ, s = sin ψ, cos δ and sin δ by Taylor to δ⁷ (for |δ| < 0.05:
    truncation < 10⁻¹⁸)."""
    d2 = d * d
    cd = 1.0 - d2 * (0.5 - d2 * (1.0 / 24.0 - d2 * (1.0 / 720.0)))
    sd = d * (1.0 - d2 * (1.0 / 6.0 - d2 * (1.0 / 120.0 - d2 * (1.0 / 5040.0))))
    return c * cd - s * sd, s * cd + c * sd


@jit_inline
def cos_sin_shift(c, s, d):
    """cos(ψ+δ), sin(ψ+δ) from c = cos ψ, s = sin ψ; Taylor in δ when small, else libm."""
    if abs(d) < SMALL:
        return taylor_shift(c, s, d)
    cd = math.cos(d)
    sd = math.sin(d)
    return c * cd - s * sd, s * cd + c * sd


LN2_HI, LN2_LO = 6.93147180369123816490e-01, 1.90821492927058770002e-10  # fdlibm's split of ln 2


@jit_inline
def tanh_v(x):
    """tanh without a libm call and without branches, so that a loop of it vectorises; within
    a few 1e-16 of tanh (tests/sitl/test_kernel_batch.py). |x| < 1/8: the odd Taylor series to
    x¹⁵ (truncation < 3e-19); else (1 − y)/(1 + y) with y = e^(−2|x|) = 2^−m e^r, |r| ≤ ln2/2
    (Cody and Waite's reduction), e^r by Taylor to r¹³ (< 5e-18) and 2^−m as a product of exact
    powers of two. NaN gives NaN, ±inf ±1."""
    t = abs(x)
    t2 = t * t
    p = -929569.0 / 638512875.0
    p = 21844.0 / 6081075.0 + t2 * p
    p = -1382.0 / 155925.0 + t2 * p
    p = 62.0 / 2835.0 + t2 * p
    p = -17.0 / 315.0 + t2 * p
    p = 2.0 / 15.0 + t2 * p
    p = -1.0 / 3.0 + t2 * p
    small = t + t * (t2 * p)
    u = -2.0 * t if t < 20.0 else -40.0  # e^-40 < 5e-18: tanh is 1 to double precision beyond
    m = int(0.5 - u * (1.0 / LN2_HI))  # 0 … 58 (truncation of a positive number: its floor)
    nf = -float(m)
    r = (u - nf * LN2_HI) - nf * LN2_LO
    e = 1.0 / 6227020800.0
    e = 1.0 / 479001600.0 + r * e
    e = 1.0 / 39916800.0 + r * e
    e = 1.0 / 3628800.0 + r * e
    e = 1.0 / 362880.0 + r * e
    e = 1.0 / 40320.0 + r * e
    e = 1.0 / 5040.0 + r * e
    e = 1.0 / 720.0 + r * e
    e = 1.0 / 120.0 + r * e
    e = 1.0 / 24.0 + r * e
    e = 1.0 / 6.0 + r * e
    e = 0.5 + r * e
    e = 1.0 + r * e
    e = 1.0 + r * e
    p2 = 0.5 if m & 1 else 1.0
    p2 *= 0.25 if m & 2 else 1.0
    p2 *= 0.0625 if m & 4 else 1.0
    p2 *= 0.00390625 if m & 8 else 1.0
    p2 *= 1.52587890625e-05 if m & 16 else 1.0
    p2 *= 2.3283064365386963e-10 if m & 32 else 1.0
    y = e * p2
    v = small if t < 0.125 else (1.0 - y) / (1.0 + y)
    return v if x >= 0.0 else (-v if x < 0.0 else x)


@jit
def thruster_steady(u, lim, out):
    """Thrust each thruster settles to for commanded ``u`` (8,): zero inside the dead band
    ``lim[2]``, else clamped to [−lim[1], lim[0]] (sitl.thruster_model.ThrusterModel.steady)."""
    for i in range(8):
        if abs(u[i]) <= lim[2, i]:
            out[i] = 0.0
        else:
            out[i] = min(max(u[i], -lim[1, i]), lim[0, i])


@jit
def inverse_dynamics(mass, lin, quad, nu, c, s, a, out):
    """F = M(Jᵀa − Sν) + C(ν)ν + D(ν)ν (autopilot.model.dynamics.inverse_dynamics) into ``out``."""
    u, v, w, r = nu[0], nu[1], nu[2], nu[3]
    m_u, m_v = mass[0], mass[1]
    ab0 = c * a[0] + s * a[1]
    ab1 = -s * a[0] + c * a[1]
    out[0] = mass[0] * (ab0 - (-r * v)) + (-m_v * v * r) + (lin[0] + quad[0] * abs(u)) * u
    out[1] = mass[1] * (ab1 - r * u) + m_u * u * r + (lin[1] + quad[1] * abs(v)) * v
    out[2] = mass[2] * (a[2] - 0.0 * r) + 0.0 * u + (lin[2] + quad[2] * abs(w)) * w
    out[3] = mass[3] * (a[3] - 0.0 * r) + (m_v - m_u) * u * v + (lin[3] + quad[3] * abs(r)) * r


# rows of the plant's work array W (:func:`rk4_lane`): row r of lane q of a block of ls lanes is
# W[r * ls + q] (flat, so that a loop over the lanes has constant strides and vectorises)
W_X, W_CP, W_SP, W_WS, W_WC = 0, 8, 9, 10, 11  # X Y Z ψ u v w r, cos ψ, sin ψ, the wave's sin, cos
W_F, W_A, W_C = 12, 16, 20  # held force (heave with −g_w), wave amplitude, 15 coefficients
W_OK, W_SAVE, NW = 35, 36, 48  # "every rotation was small", a copy of rows 0-11; rows in all


@jit_inline
def at(r, ls, q):
    """Index of row ``r``, lane ``q`` in a flat work array of ``ls`` lanes, unsigned: numba then
    emits no negative-index wrap-around, which would keep a loop over the lanes from vectorising."""
    return np.uint64(r * ls + q)


@jit
def plant_coeffs(mass, kl, kq, a_sin, W, ls, q):
    """Lane ``q``'s constant rows of ``W``: the wave amplitude and [m_u, m_v, m_v − m_u, 1/m_u,
    1/m_v, 1/m_w, 1/I_r, k_u, k_v, k_w, k_r, k_uu, k_vv, k_ww, k_rr]."""
    W[at(W_C, ls, q)] = mass[0]
    W[at(W_C + 1, ls, q)] = mass[1]
    W[at(W_C + 2, ls, q)] = mass[1] - mass[0]
    for i in range(4):
        W[(W_A + i) * ls + q] = a_sin[i]
        W[(W_C + 3 + i) * ls + q] = 1.0 / mass[i]
        W[(W_C + 7 + i) * ls + q] = kl[i]
        W[(W_C + 11 + i) * ls + q] = kq[i]


@jit_inline
def deriv(c, s, U, V, Wz, R, sw, W, ls, q):
    """Eq (1)'s right side at one RK4 stage for lane ``q`` of ``W`` (as sitl.plant.derivative):
    η̇ = J(ψ)ν with c, s = cos ψ, sin ψ, and ν̇ = M⁻¹(τ + a sin(ωt + φ) − C(ν)ν − D(ν)ν) with
    ``sw`` the wave's sine at the stage; τ (N, N m: heave with −g_w), a and the coefficients are
    the lane's constant rows. Returns (Ẋ, Ẏ, Ż, ψ̇, u̇, v̇, ẇ, ṙ)."""
    F0, F1, F2, F3 = W[at(W_F, ls, q)], W[at(W_F + 1, ls, q)], W[at(W_F + 2, ls, q)], W[at(W_F + 3, ls, q)]
    a0, a1, a2, a3 = W[at(W_A, ls, q)], W[at(W_A + 1, ls, q)], W[at(W_A + 2, ls, q)], W[at(W_A + 3, ls, q)]
    m_u, m_v, dm = W[at(W_C, ls, q)], W[at(W_C + 1, ls, q)], W[at(W_C + 2, ls, q)]
    i_mu, i_mv = W[at(W_C + 3, ls, q)], W[at(W_C + 4, ls, q)]
    i_mw, i_Ir = W[at(W_C + 5, ls, q)], W[at(W_C + 6, ls, q)]
    k_u, k_v = W[at(W_C + 7, ls, q)], W[at(W_C + 8, ls, q)]
    k_w, k_r = W[at(W_C + 9, ls, q)], W[at(W_C + 10, ls, q)]
    k_uu, k_vv = W[at(W_C + 11, ls, q)], W[at(W_C + 12, ls, q)]
    k_ww, k_rr = W[at(W_C + 13, ls, q)], W[at(W_C + 14, ls, q)]
    return (
        c * U - s * V,
        s * U + c * V,
        Wz,
        R,
        (F0 + a0 * sw + m_v * V * R - (k_u + k_uu * abs(U)) * U) * i_mu,
        (F1 + a1 * sw - m_u * U * R - (k_v + k_vv * abs(V)) * V) * i_mv,
        (F2 + a2 * sw - (k_w + k_ww * abs(Wz)) * Wz) * i_mw,
        (F3 + a3 * sw - dm * U * V - (k_r + k_rr * abs(R)) * R) * i_Ir,
    )


@jit_inline
def rk4_lane(exact, W, ls, q, h, rc, rs, wave):
    """One classical RK4 step of h on eq (1) (as sitl.plant.advance) for lane ``q`` of ``W``, in
    place: four stages of :func:`deriv` (inlined by numba, so the four are one straight run of
    arithmetic; measured with benchmarks/bench_core.py against the four stages written out: the
    single run as fast, the batch within the noise of a shared machine, < 10 %). The heading's
    cos, sin are carried by exact rotation; the wave [sin, cos] is rotated by ``rc``, ``rs`` (= cos, sin(ω h/2))
    to the half step and the end. ``exact``: rotations by libm where |δ| ≥ SMALL (cos_sin_shift);
    False: Taylor always (branch-free, so that a loop over the lanes vectorises), and row W_OK
    says whether every |δ| was below SMALL (if not, the caller redoes the step with ``exact`` from
    the copy)."""
    U, V, W_, R = W[at(W_X + 4, ls, q)], W[at(W_X + 5, ls, q)], W[at(W_X + 6, ls, q)], W[at(W_X + 7, ls, q)]
    cp0, sp0, ws, wc = W[at(W_CP, ls, q)], W[at(W_SP, ls, q)], W[at(W_WS, ls, q)], W[at(W_WC, ls, q)]
    h2 = 0.5 * h
    h6 = h / 6.0
    sa = sb = sc = 0.0
    if wave:
        sa = ws
        wc, ws = wc * rc - ws * rs, ws * rc + wc * rs
        sb = ws
        wc, ws = wc * rc - ws * rs, ws * rc + wc * rs
        sc = ws
    k1 = deriv(cp0, sp0, U, V, W_, R, sa, W, ls, q)
    d2 = h2 * k1[3]
    cp, sp = cos_sin_shift(cp0, sp0, d2) if exact else taylor_shift(cp0, sp0, d2)
    k2 = deriv(cp, sp, U + h2 * k1[4], V + h2 * k1[5], W_ + h2 * k1[6], R + h2 * k1[7], sb, W, ls, q)
    d3 = h2 * k2[3]
    cp, sp = cos_sin_shift(cp0, sp0, d3) if exact else taylor_shift(cp0, sp0, d3)
    k3 = deriv(cp, sp, U + h2 * k2[4], V + h2 * k2[5], W_ + h2 * k2[6], R + h2 * k2[7], sb, W, ls, q)
    d4 = h * k3[3]
    cp, sp = cos_sin_shift(cp0, sp0, d4) if exact else taylor_shift(cp0, sp0, d4)
    k4 = deriv(cp, sp, U + h * k3[4], V + h * k3[5], W_ + h * k3[6], R + h * k3[7], sc, W, ls, q)
    for i in range(8):  # X Y Z ψ u v w r
        W[at(W_X + i, ls, q)] += h6 * (k1[i] + 2.0 * (k2[i] + k3[i]) + k4[i])
    dP = h6 * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])  # ψ's step, by which its cos, sin turn
    cp0, sp0 = cos_sin_shift(cp0, sp0, dP) if exact else taylor_shift(cp0, sp0, dP)
    W[at(W_CP, ls, q)], W[at(W_SP, ls, q)], W[at(W_WS, ls, q)], W[at(W_WC, ls, q)] = cp0, sp0, ws, wc
    small = (abs(d2) < SMALL) & (abs(d3) < SMALL) & (abs(d4) < SMALL) & (abs(dP) < SMALL)
    W[at(W_OK, ls, q)] = 1.0 if small else 0.0
