"""Thrust allocation, eqs (31)-(33): weighted pseudo-inverse and direction-keeping desaturation.

    min ½ uᵀ W u  subject to  F = B u    →    u = B† F,  B† = W⁻¹ Bᵀ (B W⁻¹ Bᵀ)⁻¹   (eq 32)

B (eq 33) for Cyclops, with the typo of the printed first row corrected to [1 1 0 0 0 0 0 0]:

    [ 1  1  0     0     0     0    0  0 ]   surge:  u1, u2
    [ 0  0  1     1    −1    −1    0  0 ]   sway:   u3…u6
    [ 0  0  0     0     0     0    1  1 ]   heave:  u7, u8
    [ 0  0  a    −a    −a     a    0  0 ]   yaw:    u3…u6,   a = d_c sin θ_c (m)

Limits. Each thruster has its own range −u_rev,i ≤ u_i ≤ u_fwd,i (N): a T200-class propeller
gives less thrust in reverse than forward, so the limits are per thruster and asymmetric. The
daemon takes them from the thruster curves (``Thrusters.limits()``) and tightens the configured
``allocation.thrust_limit`` with them (:meth:`Allocator.limited`): the allocator, its
desaturation and the ``F_lost`` that ISMC's conditional integration sees all use the real limits.

Desaturation. Thrusters fall into independent groups (the connected components of B's
non-zero pattern: {1,2}↔surge, {7,8}↔heave, {3..6}↔sway+yaw). When a group's thrust leaves
its range, that group's forces are scaled down together until every thruster of the group is
inside its own (asymmetric) range, so the commanded direction is kept within the group (sway and
yaw keep their ratio) while the other groups are untouched: a large surge demand never steals
heave authority. The result reports what was lost.

Failed thrusters (:meth:`Allocator.without`). A failed thruster's column is removed from B and
eq (32) re-solved on the remaining columns, restricted to the DOFs those columns still span
(DOF i is controllable when e_i ∈ range(B_active)); groups and desaturation are recomputed on
the remaining thrusters. A DOF that is no longer controllable gets no thrust: its whole demand
is reported in ``F_lost``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.errors import AllocationError


def cyclops_B(d_c: float, theta_c: float) -> np.ndarray:
    """B of eq (33). ``d_c`` in m, ``theta_c`` in rad."""
    a = d_c * np.sin(theta_c)
    return np.array(
        [
            [1, 1, 0, 0, 0, 0, 0, 0],
            [0, 0, 1, 1, -1, -1, 0, 0],
            [0, 0, 0, 0, 0, 0, 1, 1],
            [0, 0, a, -a, -a, a, 0, 0],
        ],
        dtype=float,
    )


def without_thrusters(obj, failed, make):
    """``obj`` (anything with an ``active`` mask and a ``_variants`` cache) rebuilt by
    ``make(active)`` without the thrusters ``failed`` (indices); ``obj`` itself when none
    failed; one variant per set of failed thrusters, cached."""
    key = tuple(sorted({int(i) for i in failed}))
    if not key:
        return obj
    if key not in obj._variants:
        active = obj.active.copy()
        active[list(key)] = False
        obj._variants[key] = make(active)
    return obj._variants[key]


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


DOF_NAMES = ("surge", "sway", "heave", "yaw")


def _limit_vector(value, n: int, what: str) -> np.ndarray:
    v = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy()
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise AllocationError(f"{what} thrust limits must be finite and > 0 N, got {v.tolist()}")
    return v


def controllable_dofs(B: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """(n_dof,) bool: DOF i can be commanded alone (e_i ∈ range(B)), by least squares."""
    n_dof = B.shape[0]
    if B.shape[1] == 0:
        return np.zeros(n_dof, bool)
    X = np.linalg.lstsq(B, np.eye(n_dof), rcond=None)[0]
    return np.linalg.norm(B @ X - np.eye(n_dof), axis=0) < tol


def failed_force(B: np.ndarray, failed, thrusts) -> np.ndarray:
    """What the failed thrusters still push, B_f·u_f (4,): N and N·m.

    ``failed`` are thruster indices, ``thrusts`` (n,) each thruster's delivered thrust (N, e.g.
    from its ESC's rpm; 0 when unknown, non-finite as 0). A stuck thruster keeps pushing after it
    is taken out of B; allocating ``F − failed_force`` makes the remaining ones cancel it at once
    instead of leaving it to the integral (the estimator is told the true B·u the same way).
    """
    B = np.asarray(B, dtype=float)
    idx = sorted({int(i) for i in failed})
    u = np.nan_to_num(np.asarray(thrusts, dtype=float)[idx], nan=0.0, posinf=0.0, neginf=0.0)
    return B[:, idx] @ u if idx else np.zeros(B.shape[0])


class Allocator:
    """Eqs (31)-(33) with per-thruster limits ``-u_rev[i] <= u_i <= u_max[i]`` (N).

    ``u_max`` (forward) and ``u_rev`` (reverse magnitude, default ``u_max``) are scalars or (n,)
    arrays; ``active`` (n,) bool marks the usable thrusters (default all).
    """

    def __init__(self, B: np.ndarray, W: np.ndarray | None = None, u_max=50.0, u_rev=None, active=None):
        self.B = np.asarray(B, dtype=float)
        n = self.B.shape[1]
        self.W = np.eye(n) if W is None else np.asarray(W, dtype=float)
        self.u_max = _limit_vector(u_max, n, "forward")
        self.u_rev = _limit_vector(self.u_max if u_rev is None else u_rev, n, "reverse")
        full = active is None
        self.active = np.ones(n, bool) if full else np.asarray(active, bool).copy()
        if self.active.shape != (n,):
            raise AllocationError(f"active must have {n} entries, got {self.active.shape}")
        cols = np.nonzero(self.active)[0]
        B_a = self.B[:, cols]
        self.controllable = controllable_dofs(B_a)
        if full and not np.all(self.controllable):
            raise AllocationError(f"B W⁻¹ Bᵀ is singular: {', '.join(self.lost_dofs())} not controllable")
        rows = np.nonzero(self.controllable)[0]
        self.B_pinv = np.zeros((n, self.B.shape[0]))
        if len(rows):
            self.B_pinv[np.ix_(cols, rows)] = weighted_pinv(B_a[rows], self.W[np.ix_(cols, cols)])
        B_used = np.zeros_like(self.B)
        B_used[np.ix_(rows, cols)] = self.B[np.ix_(rows, cols)]
        self.groups = [g for g in _groups(B_used) if len(g[0])]
        # (G, n_thr) membership: one group scale per thruster by a matrix product (batch-friendly)
        self._member = np.zeros((len(self.groups), n), bool)
        for gi, (_, thr) in enumerate(self.groups):
            self._member[gi, thr] = True
        self._variants: dict[tuple[int, ...], Allocator] = {}
        self._group_thr = [thr.tolist() for _, thr in self.groups]  # for the one-force path
        self._member_f = self._member.T.astype(float)

    # ---------------------------------------------------------------- variants
    def limited(self, u_fwd, u_rev) -> Allocator:
        """The same allocation with each limit tightened to ``min(own, given)`` (N)."""
        n = self.B.shape[1]
        return Allocator(
            self.B,
            self.W,
            np.minimum(self.u_max, _limit_vector(u_fwd, n, "forward")),
            np.minimum(self.u_rev, _limit_vector(u_rev, n, "reverse")),
            self.active,
        )

    def without(self, failed) -> Allocator:
        """The allocation re-solved without the thrusters in ``failed`` (indices); cached."""
        return without_thrusters(self, failed, lambda active: Allocator(self.B, self.W, self.u_max, self.u_rev, active))

    def lost_dofs(self) -> tuple[str, ...]:
        """Names of the DOFs the active thrusters can no longer command."""
        return tuple(n for n, ok in zip(DOF_NAMES, self.controllable, strict=False) if not ok)

    # ---------------------------------------------------------------- allocation
    def allocate(self, F) -> AllocationResult:
        """Thrusts for the body force/torque ``F`` (4, …); each within its own range.

        A non-finite F (NaN/inf from a broken estimate) allocates zero thrust and counts as
        saturated: it must never reach the thrusters.
        """
        F = np.asarray(F, dtype=float)
        if F.ndim == 1:
            return self._allocate_one(F)
        finite = np.all(np.isfinite(F), axis=0)
        F_safe = np.where(finite, F, 0.0)
        u = self.B_pinv @ F_safe
        ext = (1,) * (u.ndim - 1)
        fwd, rev = self.u_max.reshape((-1,) + ext), self.u_rev.reshape((-1,) + ext)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            ratio = np.where(u > 0, fwd / u, np.where(u < 0, rev / -u, np.inf))
        m = self._member.reshape(self._member.shape + ext)
        if len(self.groups):
            scale = np.minimum(1.0, np.min(np.where(m, ratio[None], np.inf), axis=1))  # (G, …)
            u = u * (self._member.T.astype(float) @ scale)
        else:
            scale = np.ones((0,) + u.shape[1:])
        np.clip(u, -rev, fwd, out=u)  # guards rounding only
        delivered = self.B @ u
        saturated = np.any(scale < 1.0, axis=0) | ~finite
        return AllocationResult(u=u, F=delivered, F_lost=F_safe - delivered, scale=scale, saturated=saturated)

    def _allocate_one(self, F: np.ndarray) -> AllocationResult:
        """:meth:`allocate` for one force (the daemon's cycle): the ratios and group scales on
        floats (numpy's per-call overhead on 8-vectors was most of the cost), the three matrix
        products as in the batch path; the same operations, the same bits (a test compares)."""
        finite = all(map(math.isfinite, F.tolist()))
        F_safe = F.copy() if finite else np.zeros(4)
        u = self.B_pinv @ F_safe
        ratio = [
            f / x if x > 0 else r / -x if x < 0 else math.inf
            for x, f, r in zip(u.tolist(), self.u_max.tolist(), self.u_rev.tolist(), strict=True)
        ]
        scale = np.array([min(1.0, min((ratio[i] for i in thr), default=math.inf)) for thr in self._group_thr])
        if len(self.groups):
            u = u * (self._member_f @ scale)
        np.clip(u, -self.u_rev, self.u_max, out=u)  # guards rounding only
        delivered = self.B @ u
        saturated = np.any(scale < 1.0, axis=0) | np.logical_not(finite)  # a numpy bool, as the batch path's
        return AllocationResult(u=u, F=delivered, F_lost=F_safe - delivered, scale=scale, saturated=saturated)
