"""Truth model for simulation: eqs (1)-(5) with the plant's own parameters, integrated by RK4.

The plant is ``f(t, x, F, p)`` kept apart from any controller, written on the eight state
components x = (x, y, z, ψ, u, v, w, r). :func:`advance` is RK4 on it for one vehicle on Python
floats (hand-inlined for speed); :class:`sitl.batch_plant.BatchPlant` is the same for N
vehicles on numpy arrays. ``tests/test_plant.py`` checks both against the matrix form of
:mod:`autopilot.model` and against :func:`rk4_reference`.

Forces on the plant during one controller sample: a held force ``F`` (what the thrusters
deliver, zero-order hold), plus ``a_sin·sin(ω t + φ)`` (the wave disturbance, evaluated at each
RK4 stage time). Both are body-frame (N, N·m).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Generic, SupportsFloat, TypeVar

import numpy as np

from autopilot.model.params import VehicleParams

# One coefficient: a float for one vehicle (:meth:`PlantCoeffs.from_params`), an (N,) array for N
# (:meth:`PlantCoeffs.batch`); the integrators on Python floats take ``PlantCoeffs[float]``.
Coeff = TypeVar("Coeff", float, np.ndarray)
State = tuple[float, float, float, float, float, float, float, float]  # (x, y, z, ψ, u, v, w, r)


@dataclass(frozen=True)
class PlantCoeffs(Generic[Coeff]):
    """Coefficients of eq (1) prepared for the component form; each a float or an (N,) array."""

    m_u: Coeff
    m_v: Coeff
    i_mu: Coeff
    i_mv: Coeff
    i_mw: Coeff
    i_Ir: Coeff
    dm: Coeff  # m_v − m_u
    k_u: Coeff
    k_uu: Coeff
    k_v: Coeff
    k_vv: Coeff
    k_w: Coeff
    k_ww: Coeff
    k_r: Coeff
    k_rr: Coeff
    g_w: Coeff  # g₃ of eq (1): net buoyancy pushes towards −z

    @classmethod
    def from_params(cls, p: VehicleParams) -> PlantCoeffs[float]:
        return PlantCoeffs(
            p.m_u,
            p.m_v,
            1.0 / p.m_u,
            1.0 / p.m_v,
            1.0 / p.m_w,
            1.0 / p.I_r,
            p.m_v - p.m_u,
            p.k_u,
            p.k_uu,
            p.k_v,
            p.k_vv,
            p.k_w,
            p.k_ww,
            p.k_r,
            p.k_rr,
            p.buoyancy,
        )

    @classmethod
    def batch(
        cls, p: VehicleParams, drag_factors: np.ndarray, buoyancy: float | np.ndarray | None = None
    ) -> PlantCoeffs[np.ndarray]:
        """N vehicles: ``drag_factors`` (4, N) multiply each axis's linear and quadratic drag."""
        f = np.asarray(drag_factors, dtype=float)
        n = f.shape[1]
        one = np.ones(n)
        b = p.buoyancy * one if buoyancy is None else np.asarray(buoyancy, dtype=float) * one
        return PlantCoeffs(
            p.m_u * one,
            p.m_v * one,
            one / p.m_u,
            one / p.m_v,
            one / p.m_w,
            one / p.I_r,
            (p.m_v - p.m_u) * one,
            p.k_u * f[0],
            p.k_uu * f[0],
            p.k_v * f[1],
            p.k_vv * f[1],
            p.k_w * f[2],
            p.k_ww * f[2],
            p.k_r * f[3],
            p.k_rr * f[3],
            b,
        )


def f(
    x: Sequence[float],
    F: Sequence[float],
    c: PlantCoeffs[float],
    cos: Callable[[float], float] = math.cos,
    sin: Callable[[float], float] = math.sin,
) -> State:
    """ẋ for x = (x, y, z, ψ, u, v, w, r) and body force F = (F_u, F_v, F_w, T_r).

    Kinematics eq (4)-(5); dynamics eq (1) with C(ν)ν = [−m_v v r, m_u u r, 0, (m_v−m_u) u v],
    D(ν)ν = (k + k_|·| |ν|) ν, g = [0, 0, buoyancy, 0] (see autopilot.model.dynamics.g).
    """
    _, _, _, psi, u, v, w, r = x
    cp, sp = cos(psi), sin(psi)
    return (
        cp * u - sp * v,
        sp * u + cp * v,
        w,
        r,
        (F[0] + c.m_v * v * r - (c.k_u + c.k_uu * abs(u)) * u) * c.i_mu,
        (F[1] - c.m_u * u * r - (c.k_v + c.k_vv * abs(v)) * v) * c.i_mv,
        (F[2] - c.g_w - (c.k_w + c.k_ww * abs(w)) * w) * c.i_mw,
        (F[3] - c.dm * u * v - (c.k_r + c.k_rr * abs(r)) * r) * c.i_Ir,
    )


def advance(
    x: Iterable[SupportsFloat],
    F: Iterable[SupportsFloat],
    c: PlantCoeffs[float],
    t0: float,
    T: float,
    n_sub: int,
    a_sin: Iterable[SupportsFloat] = (0.0, 0.0, 0.0, 0.0),
    omega: float = 0.0,
    phase: float = 0.0,
) -> State:
    """Integrate one vehicle over one controller sample [t0, t0+T] with ``n_sub`` classical RK4
    steps (h = T/n_sub), on Python floats.

    ``F`` is held; the disturbance ``a_sin·sin(ω t + phase)`` varies within the sample. Returns
    the new 8-tuple state. This is :func:`f` inlined by hand (the single-vehicle study must run
    ≥ 1000× real time); ``tests/test_plant.py`` checks it against RK4 on :func:`f`.
    """
    cos, sin = math.cos, math.sin
    X, Y, Z, P, U, V, W, R = (float(q) for q in x)
    F0, F1, F2, F3 = (float(q) for q in F)
    a0, a1, a2, a3 = (float(q) for q in a_sin)
    m_u, m_v, dm, g_w = c.m_u, c.m_v, c.dm, c.g_w
    i_mu, i_mv, i_mw, i_Ir = c.i_mu, c.i_mv, c.i_mw, c.i_Ir
    k_u, k_uu, k_v, k_vv, k_w, k_ww, k_r, k_rr = c.k_u, c.k_uu, c.k_v, c.k_vv, c.k_w, c.k_ww, c.k_r, c.k_rr
    h = T / n_sub
    h2, h6 = 0.5 * h, h / 6.0
    for i in range(n_sub):
        t = t0 + i * h
        sa, sb, sc = sin(omega * t + phase), sin(omega * (t + h2) + phase), sin(omega * (t + h) + phase)
        # stage 1
        cp, sp = cos(P), sin(P)
        x1, y1, p1 = cp * U - sp * V, sp * U + cp * V, R
        u1 = (F0 + a0 * sa + m_v * V * R - (k_u + k_uu * abs(U)) * U) * i_mu
        v1 = (F1 + a1 * sa - m_u * U * R - (k_v + k_vv * abs(V)) * V) * i_mv
        w1 = (F2 + a2 * sa - g_w - (k_w + k_ww * abs(W)) * W) * i_mw
        r1 = (F3 + a3 * sa - dm * U * V - (k_r + k_rr * abs(R)) * R) * i_Ir
        # stage 2
        Pb, Ub, Vb, Wb, Rb = P + h2 * p1, U + h2 * u1, V + h2 * v1, W + h2 * w1, R + h2 * r1
        cp, sp = cos(Pb), sin(Pb)
        x2, y2, z2, p2 = cp * Ub - sp * Vb, sp * Ub + cp * Vb, Wb, Rb
        u2 = (F0 + a0 * sb + m_v * Vb * Rb - (k_u + k_uu * abs(Ub)) * Ub) * i_mu
        v2 = (F1 + a1 * sb - m_u * Ub * Rb - (k_v + k_vv * abs(Vb)) * Vb) * i_mv
        w2 = (F2 + a2 * sb - g_w - (k_w + k_ww * abs(Wb)) * Wb) * i_mw
        r2 = (F3 + a3 * sb - dm * Ub * Vb - (k_r + k_rr * abs(Rb)) * Rb) * i_Ir
        # stage 3
        Pb, Ub, Vb, Wb, Rb = P + h2 * p2, U + h2 * u2, V + h2 * v2, W + h2 * w2, R + h2 * r2
        cp, sp = cos(Pb), sin(Pb)
        x3, y3, z3, p3 = cp * Ub - sp * Vb, sp * Ub + cp * Vb, Wb, Rb
        u3 = (F0 + a0 * sb + m_v * Vb * Rb - (k_u + k_uu * abs(Ub)) * Ub) * i_mu
        v3 = (F1 + a1 * sb - m_u * Ub * Rb - (k_v + k_vv * abs(Vb)) * Vb) * i_mv
        w3 = (F2 + a2 * sb - g_w - (k_w + k_ww * abs(Wb)) * Wb) * i_mw
        r3 = (F3 + a3 * sb - dm * Ub * Vb - (k_r + k_rr * abs(Rb)) * Rb) * i_Ir
        # stage 4
        Pb, Ub, Vb, Wb, Rb = P + h * p3, U + h * u3, V + h * v3, W + h * w3, R + h * r3
        cp, sp = cos(Pb), sin(Pb)
        x4, y4, z4, p4 = cp * Ub - sp * Vb, sp * Ub + cp * Vb, Wb, Rb
        u4 = (F0 + a0 * sc + m_v * Vb * Rb - (k_u + k_uu * abs(Ub)) * Ub) * i_mu
        v4 = (F1 + a1 * sc - m_u * Ub * Rb - (k_v + k_vv * abs(Vb)) * Vb) * i_mv
        w4 = (F2 + a2 * sc - g_w - (k_w + k_ww * abs(Wb)) * Wb) * i_mw
        r4 = (F3 + a3 * sc - dm * Ub * Vb - (k_r + k_rr * abs(Rb)) * Rb) * i_Ir
        X += h6 * (x1 + 2.0 * (x2 + x3) + x4)
        Y += h6 * (y1 + 2.0 * (y2 + y3) + y4)
        Z += h6 * (W + 2.0 * (z2 + z3) + z4)
        P += h6 * (p1 + 2.0 * (p2 + p3) + p4)
        U += h6 * (u1 + 2.0 * (u2 + u3) + u4)
        V += h6 * (v1 + 2.0 * (v2 + v3) + v4)
        W += h6 * (w1 + 2.0 * (w2 + w3) + w4)
        R += h6 * (r1 + 2.0 * (r2 + r3) + r4)
    return (X, Y, Z, P, U, V, W, R)


def rk4_reference(
    x: Sequence[float],
    F: Sequence[float],
    c: PlantCoeffs[float],
    t0: float,
    T: float,
    n_sub: int,
    a_sin: Sequence[float] = (0.0, 0.0, 0.0, 0.0),
    omega: float = 0.0,
    phase: float = 0.0,
) -> tuple[float, ...]:
    """Plain RK4 on :func:`f` (readable, slow): the yardstick the fast integrators are tested on."""
    h = T / n_sub
    x = tuple(float(q) for q in x)

    def force(t: float) -> tuple[float, ...]:
        s_ = math.sin(omega * t + phase)
        return tuple(Fi + ai * s_ for Fi, ai in zip(F, a_sin, strict=True))

    for i in range(n_sub):
        t = t0 + i * h
        k1 = f(x, force(t), c)
        k2 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k1, strict=True)), force(t + 0.5 * h), c)
        k3 = f(tuple(a + 0.5 * h * b for a, b in zip(x, k2, strict=True)), force(t + 0.5 * h), c)
        k4 = f(tuple(a + h * b for a, b in zip(x, k3, strict=True)), force(t + h), c)
        x = tuple(
            a + h / 6.0 * (q1 + 2 * q2 + 2 * q3 + q4) for a, q1, q2, q3, q4 in zip(x, k1, k2, k3, k4, strict=True)
        )
    return x
