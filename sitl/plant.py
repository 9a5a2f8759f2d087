"""Truth model for simulation: eqs (1)-(5) with the plant's own parameters, integrated by RK4.

The plant is ``f(t, x, F, p)`` kept apart from any controller. It is written on the eight state
components separately, x = (x, y, z, ψ, u, v, w, r), using only arithmetic, ``abs`` and the
``cos``/``sin`` it is handed, so the same code runs on Python floats (``math``: one vehicle,
fast) and on numpy arrays of shape (N,) (``numpy``: N vehicles at once in the Monte Carlo).
``tests/test_plant.py`` checks it against the matrix form of :mod:`autopilot.model`.

Forces on the plant during one controller sample: a held force ``F`` (what the thrusters
deliver, zero-order hold), plus ``a_sin·sin(ω t + φ)`` (the wave disturbance, evaluated at each
RK4 stage time). Both are body-frame (N, N·m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.model.params import VehicleParams


@dataclass(frozen=True)
class PlantCoeffs:
    """Coefficients of eq (1) prepared for the component form; each a float or an (N,) array."""

    m_u: object
    m_v: object
    i_mu: object
    i_mv: object
    i_mw: object
    i_Ir: object
    dm: object  # m_v − m_u
    k_u: object
    k_uu: object
    k_v: object
    k_vv: object
    k_w: object
    k_ww: object
    k_r: object
    k_rr: object
    g_w: object  # g₃ of eq (1): net buoyancy pushes towards −z

    @classmethod
    def from_params(cls, p: VehicleParams) -> PlantCoeffs:
        return cls(p.m_u, p.m_v, 1.0 / p.m_u, 1.0 / p.m_v, 1.0 / p.m_w, 1.0 / p.I_r, p.m_v - p.m_u,
                   p.k_u, p.k_uu, p.k_v, p.k_vv, p.k_w, p.k_ww, p.k_r, p.k_rr, p.buoyancy)

    @classmethod
    def batch(cls, p: VehicleParams, drag_factors: np.ndarray, buoyancy=None) -> PlantCoeffs:
        """N vehicles: ``drag_factors`` (4, N) multiply each axis's linear and quadratic drag."""
        f = np.asarray(drag_factors, dtype=float)
        n = f.shape[1]
        one = np.ones(n)
        b = p.buoyancy * one if buoyancy is None else np.asarray(buoyancy, dtype=float) * one
        return cls(p.m_u * one, p.m_v * one, one / p.m_u, one / p.m_v, one / p.m_w, one / p.I_r,
                   (p.m_v - p.m_u) * one, p.k_u * f[0], p.k_uu * f[0], p.k_v * f[1], p.k_vv * f[1],
                   p.k_w * f[2], p.k_ww * f[2], p.k_r * f[3], p.k_rr * f[3], b)


def f(x, F, c: PlantCoeffs, cos=math.cos, sin=math.sin):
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


def advance(x, F, c: PlantCoeffs, t0: float, T: float, n_sub: int,
            a_sin=(0.0, 0.0, 0.0, 0.0), omega: float = 0.0, phase=0.0,
            cos=math.cos, sin=math.sin):
    """Integrate over one controller sample [t0, t0+T] with ``n_sub`` RK4 steps (h = T/n_sub).

    ``F`` is held; the disturbance ``a_sin·sin(ω t + phase)`` varies within the sample. Returns
    the new 8-tuple state.
    """
    h = T / n_sub
    h2 = 0.5 * h
    a0, a1, a2, a3 = a_sin
    F0, F1, F2, F3 = F
    for i in range(n_sub):
        t = t0 + i * h
        s_a = sin(omega * t + phase)
        s_b = sin(omega * (t + h2) + phase)
        s_c = sin(omega * (t + h) + phase)
        Fa = (F0 + a0 * s_a, F1 + a1 * s_a, F2 + a2 * s_a, F3 + a3 * s_a)
        Fb = (F0 + a0 * s_b, F1 + a1 * s_b, F2 + a2 * s_b, F3 + a3 * s_b)
        Fc = (F0 + a0 * s_c, F1 + a1 * s_c, F2 + a2 * s_c, F3 + a3 * s_c)
        k1 = f(x, Fa, c, cos, sin)
        k2 = f(tuple(xi + h2 * ki for xi, ki in zip(x, k1, strict=True)), Fb, c, cos, sin)
        k3 = f(tuple(xi + h2 * ki for xi, ki in zip(x, k2, strict=True)), Fb, c, cos, sin)
        k4 = f(tuple(xi + h * ki for xi, ki in zip(x, k3, strict=True)), Fc, c, cos, sin)
        h6 = h / 6.0
        x = tuple(xi + h6 * (q1 + 2.0 * q2 + 2.0 * q3 + q4)
                  for xi, q1, q2, q3, q4 in zip(x, k1, k2, k3, k4, strict=True))
    return x
