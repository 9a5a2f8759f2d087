"""Null-space probe: a small dither of the thrusts that B does not see (eqs 32-33).

B (eq 33) is 4×8 with rank 4, so the allocation leaves a 4-dimensional null space: thrust
patterns that change no body force, B·p = 0 (for Cyclops with every thruster active: u1 − u2 in
the surge pair, u7 − u8 in the heave pair, u3 + u5 and u4 + u6 in the vectored four). Eq (32)
picks the minimum-norm u and never moves along them; the probe does, on purpose: a stuck rotor
delivers exactly what it was commanded until the law moves its command, and until then nothing
on the bus differs from a healthy one. Dithered along the null space, every active thruster's
command moves all the time while the vehicle feels nothing, so a rotor that does not follow is
seen within about half a probe period (the health check's rpm tests).

The dither is a square wave on the control sample index ``k`` (not on the clock: a sped-up or
loaded loop's jitter would flip a clock-timed square wave at random), per null direction j of
the ACTIVE thrusters' columns::

    p_k = A Σ_j v_j (−1)^(⌊k / h⌋ + j),    h = max(1, round(1 / (2 f T)))            (N)

``A`` (N) the amplitude, ``f`` (Hz) the probe frequency, ``T`` (s) the control period, so ``h``
is the half-period in samples (f = 5 Hz at T = 0.1 s: the sign flips every sample). The v_j
are a sparse basis of null(B_g) for each group g of active thrusters (the reduced row echelon
form of an orthonormal SVD basis, each scaled to a largest entry of 1): for Cyclops every v_j
moves its own thrusters (u1 − u2, u3 + u5, u4 + u6, u7 − u8), so each active thruster that
lies in the null space swings by ±A, and none is cancelled by another direction. Why a square
wave: the health check's "rpm lag" test accepts any rotor inside the band between the command
and the command lagged by the slowest accepted spin-up (``rpm_tau_s``, 0.2 s): a sine of a few
Hz is attenuated by that lag, and a rotor stuck near the sine's mean stays inside the band; a
square wave leaves a stuck rotor ≈ A (in rpm through the curve) outside it within one half-period.

It is added to the allocated (desaturated) thrust ``u_d`` only as far as every thruster stays
inside its own asymmetric limits: per group, p_g is scaled by the largest ``s ∈ [0, 1]`` with
``−u_rev ≤ u_d + s p_g ≤ u_fwd`` (the probe gives way, never the demand). A group whose active
columns have no null space (e.g. a surge pair with one thruster failed) gets no probe; failed
thrusters get none. The groups are the connected components of the active columns' non-zero
pattern, so B·p = 0 holds per group on all four rows (the body force is unchanged whatever DOFs
are still controllable; eq 32's minimum-norm u is never moved along them by the allocation).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.allocation import without_thrusters
from autopilot.errors import AllocationError


def _components(B: np.ndarray, cols: list[int]) -> list[list[int]]:
    """Connected components of the columns ``cols`` of B (shared non-zero rows)."""
    nz = np.abs(B) > 1e-12
    left, out = set(cols), []
    while left:
        comp, frontier = set(), [min(left)]
        while frontier:
            t = frontier.pop()
            if t in comp:
                continue
            comp.add(t)
            rows = np.nonzero(nz[:, t])[0]
            frontier.extend(j for j in left if j not in comp and np.any(nz[rows, j]))
        left -= comp
        out.append(sorted(comp))
    return out


def _rref(N: np.ndarray, tol: float) -> np.ndarray:
    """Reduced row echelon form of the rows of ``N`` (same row space, sparse rows)."""
    R = N.copy()
    row = 0
    for col in range(R.shape[1]):
        if row == len(R):
            break
        piv = row + int(np.argmax(np.abs(R[row:, col])))
        if abs(R[piv, col]) <= tol:
            continue
        R[[row, piv]] = R[[piv, row]]
        R[row] /= R[row, col]
        for r in range(len(R)):
            if r != row:
                R[r] -= R[r, col] * R[row]
        row += 1
    R[np.abs(R) <= tol] = 0.0
    return R


def null_directions(B: np.ndarray, active=None, tol: float = 1e-9) -> list[tuple[list[int], np.ndarray]]:
    """Per group of active thrusters: (thruster indices, V (k, n)) with B·V[j] = 0 and every
    row's largest |entry| 1; groups with no null space are left out."""
    B = np.asarray(B, dtype=float)
    n = B.shape[1]
    act = np.ones(n, bool) if active is None else np.asarray(active, bool)
    out = []
    for comp in _components(B, [int(i) for i in np.nonzero(act)[0]]):
        Bg = B[:, comp]
        _, sv, Vt = np.linalg.svd(Bg)
        rank = int(np.sum(sv > tol * max(1.0, float(sv.max()) if sv.size else 1.0)))
        N = _rref(Vt[rank:], tol)  # (k, len(comp)): a sparse basis of null(Bg)
        if not len(N):
            continue
        N = N / np.max(np.abs(N), axis=1, keepdims=True)
        V = np.zeros((len(N), n))
        V[:, comp] = N
        out.append((comp, V))
    return out


class NullProbe:
    """The dither of the module docstring for B (4, n) with the thrusters ``active`` (n,) bool.

    ``amplitude_N`` (N, ≥ 0; 0 disables), ``freq_hz`` (Hz, > 0) and the control period
    ``period`` (s) as in the docstring.
    """

    def __init__(self, B, amplitude_N: float, freq_hz: float, period: float, active=None) -> None:
        if not (math.isfinite(amplitude_N) and amplitude_N >= 0.0):
            raise AllocationError(f"probe amplitude must be finite and >= 0 N, got {amplitude_N}")
        if not (math.isfinite(freq_hz) and freq_hz > 0.0):
            raise AllocationError(f"probe frequency must be finite and > 0 Hz, got {freq_hz}")
        if not (math.isfinite(period) and period > 0.0):
            raise AllocationError(f"control period must be finite and > 0 s, got {period}")
        self.B = np.asarray(B, dtype=float)
        self.n = self.B.shape[1]
        self.amplitude_N = float(amplitude_N)
        self.freq_hz = float(freq_hz)
        self.period = float(period)
        self.half = max(1, round(1.0 / (2.0 * self.freq_hz * self.period)))  # samples per half-period
        self.active = np.ones(self.n, bool) if active is None else np.asarray(active, bool).copy()
        self.groups = null_directions(self.B, self.active) if amplitude_N > 0 else []
        self._variants: dict[tuple[int, ...], NullProbe] = {}
        self._dirs: list[tuple[list[int], np.ndarray, np.ndarray]] = []  # per group: (thrusters, V, j)
        j = 0
        for comp, V in self.groups:
            self._dirs.append((comp, V, np.arange(j, j + len(V))))
            j += len(V)

    @property
    def enabled(self) -> bool:
        return bool(self._dirs)

    def raw(self, k: int) -> list[tuple[list[int], np.ndarray]]:
        """Per group: (thrusters, p_g (n,)) at control sample ``k``, before the limits (N)."""
        m = int(k) // self.half
        return [(comp, self.amplitude_N * (np.where((m + js) % 2 == 0, 1.0, -1.0) @ V)) for comp, V, js in self._dirs]

    def apply(self, u, k: int, u_fwd, u_rev) -> tuple[np.ndarray, np.ndarray]:
        """(u + p, p): the probe at control sample ``k`` added to the allocated thrust ``u`` (n,)
        (N), each group's p scaled down until every thruster is within ``[−u_rev, u_fwd]`` (N)."""
        u = np.asarray(u, dtype=float)
        p = np.zeros(self.n)
        if not self._dirs or not np.all(np.isfinite(u)):
            return u.copy(), p
        fwd = np.broadcast_to(np.asarray(u_fwd, dtype=float), (self.n,))
        rev = np.broadcast_to(np.asarray(u_rev, dtype=float), (self.n,))
        for comp, pg in self.raw(k):
            s = 1.0
            for i in comp:
                x = pg[i]
                if x != 0.0:
                    room = fwd[i] - u[i] if x > 0 else u[i] + rev[i]
                    s = min(s, max(room, 0.0) / abs(x))
            p += s * pg
        return u + p, p

    def without(self, failed) -> NullProbe:
        """The probe for the same B without the thrusters ``failed`` (indices); cached."""
        return without_thrusters(
            self, failed, lambda active: NullProbe(self.B, self.amplitude_N, self.freq_hz, self.period, active)
        )
