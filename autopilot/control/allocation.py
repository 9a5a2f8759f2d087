"""Thrust allocation, eqs (31)-(33): weighted pseudo-inverse and direction-keeping desaturation.

    min ½ uᵀ W u  subject to  F = B u    →    u = B† F,  B† = W⁻¹ Bᵀ (B W⁻¹ Bᵀ)⁻¹   (eq 32)

B (eq 33) for Cyclops, with the typo of the printed first row corrected to [1 1 0 0 0 0 0 0]:

    [ 1  1  0     0     0     0    0  0 ]   surge:  u1, u2
    [ 0  0  1     1    −1    −1    0  0 ]   sway:   u3…u6
    [ 0  0  0     0     0     0    1  1 ]   heave:  u7, u8
    [ 0  0  a    −a    −a     a    0  0 ]   yaw:    u3…u6,   a = d_c sin θ_c (m)

Desaturation. Thrusters fall into independent groups (the connected components of B's
non-zero pattern: {1,2}↔surge, {7,8}↔heave, {3..6}↔sway+yaw). When a group's largest thrust
exceeds the limit, that group's forces are scaled down together, so the commanded direction is
kept within the group (sway and yaw keep their ratio) while the other groups are untouched: a
large surge demand never steals heave authority. The result reports what was lost.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.errors import AllocationError


def cyclops_B(d_c: float, theta_c: float) -> np.ndarray:
    """B of eq (33). ``d_c`` in m, ``theta_c`` in rad."""
    a = d_c * np.sin(theta_c)
    return np.array([
        [1, 1, 0, 0, 0, 0, 0, 0],
        [0, 0, 1, 1, -1, -1, 0, 0],
        [0, 0, 0, 0, 0, 0, 1, 1],
        [0, 0, a, -a, -a, a, 0, 0],
    ], dtype=float)


def weighted_pinv(B: np.ndarray, W: np.ndarray) -> np.ndarray:
    """B† = W⁻¹ Bᵀ (B W⁻¹ Bᵀ)⁻¹, eq (32)."""
    W_inv = np.linalg.inv(W)
    G = B @ W_inv @ B.T
    if np.linalg.cond(G) > 1e12:
        raise AllocationError(f"B W⁻¹ Bᵀ is singular (condition number {np.linalg.cond(G):.3g})")
    return W_inv @ B.T @ np.linalg.inv(G)


def _groups(B: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Connected components of the bipartite axis–thruster graph: (axes, thrusters) pairs."""
    n_axes, n_thr = B.shape
    nz = np.abs(B) > 1e-12
    seen_t = np.zeros(n_thr, bool)
    out = []
    for t0 in range(n_thr):
        if seen_t[t0]:
            continue
        thr, axes, frontier = {t0}, set(), [t0]
        while frontier:
            t = frontier.pop()
            for ax in np.nonzero(nz[:, t])[0]:
                if ax not in axes:
                    axes.add(int(ax))
                    for t2 in np.nonzero(nz[ax])[0]:
                        if int(t2) not in thr:
                            thr.add(int(t2))
                            frontier.append(int(t2))
        seen_t[list(thr)] = True
        out.append((np.array(sorted(axes), int), np.array(sorted(thr), int)))
    return out


@dataclass(frozen=True)
class AllocationResult:
    """``u`` thrusts (N, shape (8, …)); ``F`` the force actually delivered (= B u);
    ``F_lost`` = commanded − delivered; ``scale`` per group (1 = unsaturated);
    ``saturated`` True where any group was scaled."""

    u: np.ndarray
    F: np.ndarray
    F_lost: np.ndarray
    scale: np.ndarray
    saturated: np.ndarray


class Allocator:
    """Eqs (31)-(33) with per-thruster limits ±``u_max`` (N)."""

    def __init__(self, B: np.ndarray, W: np.ndarray | None = None, u_max: float = 50.0):
        self.B = np.asarray(B, dtype=float)
        self.W = np.eye(self.B.shape[1]) if W is None else np.asarray(W, dtype=float)
        if not (u_max > 0):
            raise AllocationError(f"thrust limit must be > 0 N, got {u_max}")
        self.u_max = float(u_max)
        self.B_pinv = weighted_pinv(self.B, self.W)
        self.groups = _groups(self.B)
        # (G, n_thr) membership: one group scale per thruster by a matrix product (batch-friendly)
        self._member = np.zeros((len(self.groups), self.B.shape[1]))
        for gi, (_, thr) in enumerate(self.groups):
            self._member[gi, thr] = 1.0

    def allocate(self, F) -> AllocationResult:
        """Thrusts for the body force/torque ``F`` (4, …); never above ``u_max`` in magnitude.

        A non-finite F (NaN/inf from a broken estimate) allocates zero thrust and counts as
        saturated: it must never reach the thrusters.
        """
        F = np.asarray(F, dtype=float)
        finite = np.all(np.isfinite(F), axis=0)
        F_safe = np.where(finite, F, 0.0)
        u = self.B_pinv @ F_safe
        absu = np.abs(u)
        m = self._member.reshape(self._member.shape + (1,) * (u.ndim - 1))
        peak = np.max(m * absu, axis=1)  # (G, …) largest thrust per group
        scale = np.minimum(1.0, self.u_max / np.maximum(peak, 1e-300))
        u = u * (self._member.T @ scale)
        np.clip(u, -self.u_max, self.u_max, out=u)  # guards rounding only
        delivered = self.B @ u
        saturated = np.any(scale < 1.0, axis=0) | ~finite
        return AllocationResult(u=u, F=delivered, F_lost=F_safe - delivered, scale=scale,
                                saturated=saturated)
