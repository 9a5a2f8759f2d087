"""The compiled kernel (:mod:`sitl.kernel_batch`'s loop on :mod:`sitl.kernel_core`'s pieces) behind
the study, the batch and Monte Carlo: a batch runs in blocks of ``LANES`` vehicles, a traced single
run as a block of one lane, on the same compiled control law, plant, allocation and scoring.

It is used when numba is installed (the ``sitl`` extra) unless ``AUV_SITL_KERNEL=numpy``; the
numpy code of :mod:`sitl.study` and :mod:`sitl.montecarlo` stays the reference and the fallback.
Nothing is compiled by hand: the first call compiles (20-40 s here, reported by
:func:`compile_report`) and numba caches the machine code for the next process.

This module packs the typed configuration (vehicle, scenario, gains) into the kernel's arrays.
"""

from __future__ import annotations

import os
import time
from contextlib import contextmanager

import numpy as np

from autopilot.control.gains import GainSet, Switching
from autopilot.control.modes import Mode
from sitl import kernel_batch as batch
from sitl import kernel_core as core

_FORCED: list[str] = []  # use("numpy") stack for tests and comparisons
_COMPILE: dict = {}  # kernel name -> (first-call seconds, loaded from numba's cache)
PARALLEL_MIN = 2 * batch.LANES  # vehicles: below this the thread pool costs more than it gives


def available() -> bool:
    """True when numba is importable (the kernel compiles)."""
    return core.numba is not None


def enabled() -> bool:
    """Whether the study and the batch use the kernel now."""
    if _FORCED:
        return _FORCED[-1] == "numba" and available()
    return available() and os.environ.get("AUV_SITL_KERNEL", "numba").lower() != "numpy"


@contextmanager
def use(which: str):
    """``with use("numpy"):`` run the reference path (or ``"numba"``) inside the block."""
    if which not in ("numpy", "numba"):
        raise ValueError(f"kernel must be numpy or numba, got {which!r}")
    _FORCED.append(which)
    try:
        yield
    finally:
        _FORCED.pop()


def compile_report() -> str:
    """One line: how long the first call took and whether it came from numba's cache."""
    if not available():
        return "kernel: numba not installed, using the numpy reference (pip install 'auv-autopilot[sitl]')"
    if not _COMPILE:
        return "kernel: not used yet"
    where = f"cache in {core.numba.config.CACHE_DIR or 'sitl/__pycache__'}" if core.CACHED else "no writable cache"
    parts = [
        f"{name} {'loaded from cache' if hit else 'compiled'} in {sec:.2f} s" for name, (sec, hit) in _COMPILE.items()
    ]
    return f"kernel: first call: {', '.join(parts)} ({where})"


# ------------------------------------------------------------------------- packing
def pack_gains(gs: GainSet) -> np.ndarray:
    """(NG, 4) rows of :mod:`sitl.kernel_core` for one gain set."""
    g = np.zeros((core.NG, 4))
    g[core.G_KX], g[core.G_KV] = gs.pd.k_x, gs.pd.k_v
    g[core.G_LAM], g[core.G_SMC_KSW], g[core.G_SMC_OMEGA] = gs.smc.lam, gs.smc.k_sw, gs.smc.omega
    i = gs.ismc
    g[core.G_KP], g[core.G_KI], g[core.G_KD] = i.k_p, i.k_i, i.k_d
    g[core.G_ISMC_KSW], g[core.G_ISMC_OMEGA] = i.k_sw, i.omega
    g[core.G_FLAGS] = (i.s_limit, gs.smc.switching is Switching.SIGN, i.switching is Switching.SIGN, 0.0)
    return g


def _reference_table(spec, t):
    """η_r, η̇_r, η̈_r (len(t), 4) of a ReferenceSpec at times ``t`` (the classes of
    autopilot.control.reference, on an array of times)."""
    n = t.shape[0]
    r = np.tile(np.asarray(spec.start, dtype=float), (n, 1))
    rd, rdd = np.zeros((n, 4)), np.zeros((n, 4))
    if spec.kind == "step":  # Step(value, start) with t0 = 0: the value from t = 0 on
        r[:] = np.where((t >= 0.0)[:, None], np.asarray(spec.value, dtype=float), r)
    elif spec.kind == "ramp":
        rate = np.asarray(spec.rate, dtype=float)
        r = r + rate * t[:, None]
        rd[:] = rate
    elif spec.kind == "cosine":
        w = 2.0 * np.pi / spec.period
        i, A = spec.axis, spec.amplitude
        r[:, i] += A * (1.0 - np.cos(w * t))
        rd[:, i] = A * w * np.sin(w * t)
        rdd[:, i] = A * w * w * np.cos(w * t)
    return r, rd, rdd


def references(scn, K: int):
    """(r_c, rd_c, rdd_c, r_t) (K, 4) each: what the controller is given and the true η_r."""
    T, d = scn.period, scn.sensors.delay_samples
    t = np.arange(K) * T
    t_ref = t - d * T if scn.sensors.reference_at_measurement_time else t
    r_c, rd_c, rdd_c = _reference_table(scn.reference, np.maximum(t_ref, 0.0))
    r_t = r_c if d == 0 or not scn.sensors.reference_at_measurement_time else _reference_table(scn.reference, t)[0]
    return r_c, rd_c, rdd_c, r_t


def schedule(scn, mode, K: int):
    """(sched_k, sched_mode) int64 arrays: the sample at which each mode is engaged."""
    if mode:
        ev = [(0.0, Mode.parse(mode))]
    else:
        ev = [(ph.t, Mode.parse(ph.mode)) for ph in scn.phases]
    if not ev:
        raise ValueError(f"scenario {scn.name}: give a controller or a phase schedule")
    ks, ms = [], []
    nxt = 0
    for k in range(K):  # the study's rule: engage at the first sample with t_event <= t + 1e-9
        while nxt < len(ev) and ev[nxt][0] <= k * scn.period + 1e-9:
            ks.append(k)
            ms.append(int(ev[nxt][1]))
            nxt += 1
    return np.array(ks, dtype=np.int64), np.array(ms, dtype=np.int64)


def thrusters(vehicle, scn):
    """(tau, limits (3, 8)) of the thruster model (sitl.thruster_model) when the scenario has a
    spin-up time constant; (0, zeros) for ideal thrusters."""
    tau = float(getattr(scn.sitl.escs, "spinup_tau_s", 0.0))
    if tau <= 0.0:
        return 0.0, np.zeros((3, 8))
    from sitl.thruster_model import ThrusterModel

    m = ThrusterModel.from_vehicle(vehicle, tau)
    return m.tau, np.ascontiguousarray([m.forward_N, m.reverse_N, m.min_thrust_N], dtype=float)


def _alloc(vehicle):
    a = vehicle.allocation.allocator()
    grp = np.zeros(a.B.shape[1], dtype=np.int64)
    for gi, (_, thr) in enumerate(a.groups):
        grp[thr] = gi
    n = a.B.shape[1]
    fwd = np.broadcast_to(np.asarray(a.u_max, dtype=float), (n,))
    rev = np.broadcast_to(np.asarray(getattr(a, "u_rev", a.u_max), dtype=float), (n,))  # asymmetric where given
    return np.ascontiguousarray(a.B_pinv), np.ascontiguousarray(a.B), grp, len(a.groups), np.array([fwd, rev])


def pack(vehicle, scn, mode, drag, phase, noise, rand, gains, record: bool = False) -> tuple:
    """The kernel's arguments (P, stats, trace, record) for n vehicles: P the tuple of inputs
    (:mod:`sitl.kernel_core` lists them), the outputs stats (n, NS) and trace (n, K, NT) (a dummy
    (1, 1, NT) unless ``record``), and the record flag."""
    p = vehicle.model
    K, T = scn.n_samples, scn.period
    n = drag.shape[1]
    if isinstance(gains, GainSet):
        gains = np.broadcast_to(pack_gains(gains), (n, core.NG, 4))
    gains = np.ascontiguousarray(gains, dtype=float)
    dist = scn.disturbance
    r_c, rd_c, rdd_c, r_t = references(scn, K)
    t = np.arange(K) * T
    t0w, t1w = scn.steady_state
    win = (t0w - 1e-9 <= t) & (t <= t1w + 1e-9)
    sk, sm = schedule(scn, mode, K)
    Bp, B, grp, n_grp, u_lim = _alloc(vehicle)
    mass = np.array(p.masses, dtype=float)
    klin = np.ascontiguousarray((p.linear_drag[:, None] * drag).T)
    kquad = np.ascontiguousarray((p.quadratic_drag[:, None] * drag).T)
    g_w = float(p.buoyancy if scn.buoyancy is None else scn.buoyancy)
    noise = np.zeros((n, 0, 8)) if noise is None else np.ascontiguousarray(noise, dtype=float)
    rand = np.zeros((n, 0, 4)) if rand is None else np.ascontiguousarray(rand, dtype=float)
    a, omega, c, _ = dist.forces()
    a_sin, d_const = np.array(a, dtype=float), np.array(c, dtype=float)
    thr_tau, thr_lim = thrusters(vehicle, scn)
    stats = np.zeros((n, core.NS))
    trace = np.zeros((n if record else 1, K if record else 1, core.NT))
    return (
        (
            mass,
            np.array(p.linear_drag, dtype=float),
            np.array(p.quadratic_drag, dtype=float),
            klin,
            kquad,
            g_w,
            gains,
            sk,
            sm,
            float(vehicle.control.bumpless_tau),
            Bp,
            B,
            grp,
            n_grp,
            u_lim,
            r_c,
            rd_c,
            rdd_c,
            r_t,
            win,
            noise,
            rand,
            d_const,
            a_sin,
            omega,
            np.ascontiguousarray(phase, dtype=float),
            np.ascontiguousarray(np.stack([np.sin(omega * t), np.cos(omega * t)], axis=1)),  # the wave at t = kT
            np.array(scn.reference.start, dtype=float),
            float(T),
            int(scn.substeps),
            int(scn.sensors.delay_samples),
            thr_tau,
            thr_lim,
        ),
        stats,
        trace,
        bool(record),
    )


def run(vehicle, scn, mode, drag, phase, noise, rand, gains, record: bool = False):
    """Run the kernel for n vehicles. ``drag`` (4, n) drag factors; ``phase`` (n,) wave phase;
    ``noise`` (n, K, 8) or None; ``rand`` (n, K, 4) or None; ``gains`` a GainSet or (n, NG, 4).
    Returns (stats (n, NS), trace (n, K, NT) or None)."""
    args = pack(vehicle, scn, mode, drag, phase, noise, rand, gains, record)
    stats, trace, n = args[1], args[2], drag.shape[1]
    if record:  # traces: each vehicle a block of one lane
        fn = batch.run_serial
    else:  # statistics: blocks of batch.LANES vehicles, the same code whatever n
        fn = batch.run_batch_serial if n < PARALLEL_MIN else batch.run_batch
    key = fn.__name__
    if key not in _COMPILE and available():
        t0 = time.perf_counter()
        fn(*args)
        st = getattr(fn, "stats", None)
        _COMPILE[key] = (time.perf_counter() - t0, bool(st and sum(st.cache_hits.values())))
    else:
        fn(*args)
    return stats, (trace if record else None)


def study_draws(scn, seed):
    """The single run's random numbers, as :func:`sitl.study.simulate` draws them: measurement
    noise per sample from ``default_rng(seed)`` (η then ν), the random force from its own stream."""
    K = scn.n_samples
    sd = scn.seed if seed is None else seed
    n = scn.sensors.noise
    sig = np.array([n.position, n.position, n.depth, n.heading, n.velocity, n.velocity, n.velocity, n.yaw_rate])
    noise = None
    if np.any(sig > 0):
        noise = (np.random.default_rng(sd).standard_normal((K, 8)) * sig)[None]
    dist = scn.disturbance
    d_rand = np.asarray(dist.forces()[3], dtype=float)
    rand = (d_rand * np.random.default_rng([sd, 1]).uniform(-1.0, 1.0, (K, 4)))[None]
    return noise, rand


def simulate_study(vehicle, scn, mode=None, seed=None):
    """:func:`sitl.study.simulate` on the kernel: the same Trace."""
    from sitl.study import Trace

    noise, rand = study_draws(scn, seed)
    drag = np.asarray(scn.drag_factor, dtype=float)[:, None]
    gains = scn.gains or vehicle.control.gains
    _, tr = run(vehicle, scn, mode, drag, np.array([scn.disturbance.sinusoid.phase]), noise, rand, gains, record=True)
    tr = tr[0]
    K = scn.n_samples
    c = core
    return Trace(
        np.arange(K) * scn.period,
        tr[:, c.T_ETA : c.T_ETA + 4].copy(),
        tr[:, c.T_NU : c.T_NU + 4].copy(),
        tr[:, c.T_REF : c.T_REF + 4].copy(),
        tr[:, c.T_F : c.T_F + 4].copy(),
        tr[:, c.T_FD : c.T_FD + 4].copy(),
        tr[:, c.T_U : c.T_U + 8].copy(),
        tr[:, c.T_S : c.T_S + 4].copy(),
        tr[:, c.T_SAT] != 0.0,
        tr[:, c.T_MODE].astype(int),
    )
