"""Stability of the *sampled* closed loop: 100 ms zero-order hold plus d samples of delay.

Linearised inside the boundary layer (tanh(s/Ω) ≈ s/Ω) and with exact nonlinear cancellation,
each axis's error obeys ë = −a with a = K_e·e_m + K_v·ė_m + K_i·I, where e_m(k) = e(k−d) is the
error measured d samples late and I(k) = I(k−1) + T·e_m(k). The effective gains are

- PD+NC:  K_e = k_x,                      K_v = k_v,                    K_i = 0
- SMC:    K_e = λ·k_sw/Ω,                 K_v = λ + k_sw/Ω,             K_i = 0
- ISMC:   K_e = k_i/k_d + k_p·k_sw/(k_d Ω), K_v = k_p/k_d + k_sw/Ω,     K_i = k_i·k_sw/(k_d Ω)

With the zero-order hold over T the true error evolves as e⁺ = e + T·ė − (T²/2)·a and
ė⁺ = ė − T·a. Stacking [e, ė, I(k−1), (e, ė) at k−1 … k−d] gives a (3+2d)-square matrix whose
spectral radius ρ must be < 1. ρ ignores saturation, so ρ < 1 is necessary, not sufficient; we
ask for a margin (ρ ≤ ρ_max, default 0.98).

With ``sign`` switching the law has no linear region; the check then uses the equivalent-control
part only (k_sw = 0) and says so.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.control.gains import AXES, GainSet, ISMCGains, PDGains, SMCGains, Switching
from autopilot.errors import GainError


def effective_gains(gains) -> np.ndarray:
    """(4, 3) array of [K_e, K_v, K_i] per axis for a PD, SMC or ISMC gain set."""
    out = np.zeros((4, 3))
    for i in range(4):
        if isinstance(gains, PDGains):
            out[i] = (gains.k_x[i], gains.k_v[i], 0.0)
        elif isinstance(gains, SMCGains):
            lam = gains.lam[i]
            q = gains.k_sw[i] / gains.omega[i] if gains.switching is Switching.TANH else 0.0
            out[i] = (lam * q, lam + q, 0.0)
        elif isinstance(gains, ISMCGains):
            kp, ki, kd = gains.k_p[i], gains.k_i[i], gains.k_d[i]
            q = gains.k_sw[i] / gains.omega[i] if gains.switching is Switching.TANH else 0.0
            out[i] = (ki / kd + kp * q / kd, kp / kd + q, ki * q / kd)
        else:
            raise TypeError(f"not a gain set: {gains!r}")
    return out


def closed_loop_matrix(K_e: float, K_v: float, K_i: float, T: float, d: int) -> np.ndarray:
    """The (3+2d)-square one-step matrix of the linearised sampled loop (see module docstring)."""
    n = 3 + 2 * d
    A = np.zeros((n, n))
    # measured error and rate: the current state when d = 0, the oldest delayed copy otherwise
    im_e, im_v = (0, 1) if d == 0 else (3 + 2 * (d - 1), 4 + 2 * (d - 1))
    # a = K_e e_m + K_v ė_m + K_i (I_prev + T e_m)
    a = np.zeros(n)
    a[im_e] += K_e + K_i * T
    a[im_v] += K_v
    a[2] += K_i
    A[0, 0] += 1.0
    A[0, 1] += T
    A[0] -= 0.5 * T * T * a
    A[1, 1] += 1.0
    A[1] -= T * a
    A[2, 2] = 1.0
    A[2, im_e] += T
    if d > 0:  # the delay line shifts by one sample
        A[3, 0] = 1.0
        A[4, 1] = 1.0
        for j in range(1, d):
            A[3 + 2 * j, 3 + 2 * (j - 1)] = 1.0
            A[4 + 2 * j, 4 + 2 * (j - 1)] = 1.0
    return A


def spectral_radius(K_e: float, K_v: float, K_i: float, T: float, d: int) -> float:
    """ρ of :func:`closed_loop_matrix`. Without integral action (K_i = 0) the integrator state
    is disconnected from the loop, so its eigenvalue of 1 is dropped."""
    A = closed_loop_matrix(K_e, K_v, K_i, T, d)
    if K_i == 0.0:
        A = np.delete(np.delete(A, 2, axis=0), 2, axis=1)
    return float(np.max(np.abs(np.linalg.eigvals(A))))


@dataclass(frozen=True)
class SampledReport:
    """Spectral radius per axis of one controller's sampled loop."""

    controller: str
    rho: tuple  # per axis
    period: float  # s
    delay: int  # samples
    rho_max: float
    note: str = ""

    @property
    def margin(self) -> float:
        """ρ_max − max ρ: positive when every axis passes."""
        return self.rho_max - max(self.rho)

    @property
    def ok(self) -> bool:
        return self.margin >= 0

    def describe(self) -> str:
        parts = ", ".join(f"{a} ρ={r:.3f}" for a, r in zip(AXES, self.rho, strict=True))
        return (f"{self.controller}: T={self.period:g} s, delay {self.delay} sample(s): {parts}; "
                f"limit ρ ≤ {self.rho_max:g}" + (f" ({self.note})" if self.note else ""))


def check_sampled(name: str, gains, T: float, d: int, rho_max: float = 0.98) -> SampledReport:
    """Spectral radius of each axis's linearised sampled loop for one controller's gains."""
    K = effective_gains(gains)
    rho = tuple(spectral_radius(*K[i], T, d) for i in range(4))
    note = ""
    if getattr(gains, "switching", None) is Switching.SIGN:
        note = "sign switching: only the equivalent-control part is checked; expect chattering"
    return SampledReport(name, rho, T, d, rho_max, note)


def validate_sampled(gs: GainSet, T: float, d: int, rho_max: float = 0.98) -> dict:
    """Check all three controllers; raise :class:`GainError` naming the first failing one.

    Returns ``{name: SampledReport}`` when all pass.
    """
    reports = {name: check_sampled(name, getattr(gs, name), T, d, rho_max)
               for name in ("pd", "smc", "ismc")}
    for name, rep in reports.items():
        if not rep.ok:
            worst = AXES[int(np.argmax(rep.rho))]
            verdict = "unstable" if max(rep.rho) >= 1.0 else "too little stability margin"
            raise GainError(
                f"sampled loop {verdict} on {worst}: {rep.describe()}. With measurement delay the "
                f"sliding-mode gain k_sw/Ω acts as a high linear gain and the loop falls into a "
                f"saturated limit cycle; widen the boundary layer Ω or lower k_sw "
                f"(see docs/gains.md)", key=f"{name}.{'k_sw' if name != 'pd' else 'k_x'}")
    return reports
