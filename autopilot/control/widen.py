"""The smallest boundary layer Ω per axis that keeps the sampled loop stable at a delay.

The sliding-mode laws' switching term is, inside the boundary layer, a linear gain k_sw/Ω
(:mod:`autopilot.control.sampled`: SMC K_e = λ·k_sw/Ω, K_v = λ + k_sw/Ω; ISMC K_e = k_i/k_d +
k_p·k_sw/(k_d Ω), K_v = k_p/k_d + k_sw/Ω, K_i = k_i·k_sw/(k_d Ω)). Widening Ω lowers that gain
and buys back phase margin lost to delay. :func:`smallest_omega` finds, for one axis of one
law, the smallest Ω in [Ω_configured, Ω_max] whose loop has ρ ≤ ρ_max at a delay of ``d``
samples (fractional allowed), by a geometric scan then bisection (to ``rel_tol``).

ρ is not monotone in Ω without bound: as Ω → ∞ the SMC position gain λ·k_sw/Ω vanishes and ρ
creeps back to 1. The scan therefore takes the first passing Ω above the configured one, which
is the answer the daemon needs (the least softening that passes), and reports None when none
up to Ω_max passes.

:func:`guard_delay` is the delay the guard checks (samples). Without the state predictor it is
the measured delay. The predictor's own check (:func:`~autopilot.control.sampled.predictor_loop_matrix`
with a model that knows the delay) is blind to delay when the thrusters are instant: its
nonzero eigenvalues are the delay-free loop's at any d. Through the stack that is not what
flies: flights that read late (measured delay 0.33-0.51 s with the predictor on) limit-cycled.
The guard therefore trusts the predictor up to ``trust`` samples and counts the excess as
uncompensated measurement delay on top of the configured ``base`` (``control.delay_samples``).
Pure: numpy only, no I/O.
"""

from __future__ import annotations

from dataclasses import replace

from autopilot.control.gains import GainSet, ISMCGains, SMCGains, Switching
from autopilot.control.sampled import spectral_radius

LAWS = ("smc", "ismc")  # the laws with a boundary layer


def guard_delay(d_measured: float, *, predicted: bool, trust: float, base: float) -> float:
    """The delay (samples) the guard checks: ``d_measured`` without the predictor; with it,
    ``base`` + the part of ``d_measured`` beyond ``trust`` samples (module docstring)."""
    if not predicted:
        return float(d_measured)
    return float(base) + max(0.0, float(d_measured) - float(trust))


def axis_gains(law: SMCGains | ISMCGains, i: int, omega: float) -> tuple[float, float, float]:
    """(K_e, K_v, K_i) of axis ``i`` of ``law`` with its boundary layer set to ``omega``."""
    q = law.k_sw[i] / omega if law.switching is Switching.TANH else 0.0
    if isinstance(law, SMCGains):
        lam = law.lam[i]
        return lam * q, lam + q, 0.0
    kp, ki, kd = law.k_p[i], law.k_i[i], law.k_d[i]
    return ki / kd + kp * q / kd, kp / kd + q, ki * q / kd


def axis_rho(law: SMCGains | ISMCGains, i: int, omega: float, T: float, d: float, tau_s: float = 0.0) -> float:
    """ρ of axis ``i``'s linearised sampled loop with Ω = ``omega`` at ``d`` samples of delay."""
    return spectral_radius(*axis_gains(law, i, omega), T, d, tau_s)


def smallest_omega(
    law: SMCGains | ISMCGains,
    i: int,
    T: float,
    d: float,
    rho_max: float,
    omega_max: float,
    tau_s: float = 0.0,
    rel_tol: float = 0.01,
) -> float | None:
    """The smallest Ω ≥ the configured one (m/s or rad/s) for axis ``i`` with ρ ≤ ``rho_max``
    at ``d`` samples; the configured Ω when it passes; None when nothing up to ``omega_max``
    does. A sign-switching law has no boundary layer to widen: its configured Ω or None."""
    lo = float(law.omega[i])
    if axis_rho(law, i, lo, T, d, tau_s) <= rho_max:
        return lo
    if law.switching is not Switching.TANH or omega_max <= lo:
        return None
    # geometric scan for the first passing Ω (steps of 25 %), then bisect the last bracket
    hi = None
    w = lo
    while w < omega_max:
        prev, w = w, min(w * 1.25, omega_max)
        if axis_rho(law, i, w, T, d, tau_s) <= rho_max:
            lo, hi = prev, w
            break
    if hi is None:
        return None
    while hi - lo > rel_tol * lo:
        mid = 0.5 * (lo + hi)
        if axis_rho(law, i, mid, T, d, tau_s) <= rho_max:
            hi = mid
        else:
            lo = mid
    return hi


def widened_omegas(
    gains: GainSet, T: float, d: float, rho_max: float, omega_max: tuple, tau_s: float = 0.0
) -> tuple[dict[str, tuple], tuple[bool, ...]]:
    """Per law ("smc", "ismc") the Ω per axis to fly at ``d`` samples, and per axis whether no
    Ω up to ``omega_max`` passes (then that axis gets ``omega_max``, the softest on offer)."""
    out: dict[str, tuple] = {}
    beyond = [False] * 4
    memo: dict[tuple, float | None] = {}  # axes with the same gains (surge and heave, as shipped) search once
    for name in LAWS:
        law = getattr(gains, name)
        row = []
        for i in range(4):
            top = max(float(omega_max[i]), law.omega[i])
            key = (name, law.omega[i], top, *axis_gains(law, i, 1.0))
            if key not in memo:
                memo[key] = smallest_omega(law, i, T, d, rho_max, top, tau_s)
            w = memo[key]
            if w is None:
                beyond[i] = True
                w = max(float(omega_max[i]), law.omega[i])
            row.append(w)
        out[name] = tuple(row)
    return out, tuple(beyond)


def with_omegas(gains: GainSet, omegas: dict[str, tuple]) -> GainSet:
    """``gains`` with the sliding-mode laws' Ω replaced (the laws' own checks rerun)."""
    return replace(
        gains,
        smc=replace(gains.smc, omega=tuple(omegas["smc"])),
        ismc=replace(gains.ismc, omega=tuple(omegas["ismc"])),
    )
