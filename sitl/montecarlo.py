"""``auv-sitl montecarlo``: N vehicles simulated at once, vectorised over the batch.

Each vehicle draws its own drag (uniform within ±spread of the controller's, per axis), its own
random-disturbance sequence and wave phase; all share the scenario's reference and gains.
Arrays are (4, N) for forces and errors and (8, N) for the plant state.
"""

from __future__ import annotations

import json
import logging
import math
import os
import sys
import time
from collections import deque
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from autopilot.config import VehicleConfig
from autopilot.control.common import ControlInput
from autopilot.control.modes import ControllerBank, Mode
from autopilot.model.dynamics import wrap_angle
from sitl.batch_plant import BatchPlant
from sitl.scenario import AXIS_NAMES, Scenario, load_scenario
from sitl.thruster_model import ThrusterModel, lag, lag_mean

UNSTABLE_ERROR = 1.0  # m or rad: a run whose error exceeds this in the steady-state window diverged


@dataclass
class BatchResult:
    """Per-run figures over the steady-state window, each (4, N) or (N,)."""

    rms_error: np.ndarray  # (4, N)
    rms_control: np.ndarray  # (4, N) commanded body force (N, N·m)
    saturated_fraction: np.ndarray  # (N,)
    unstable: np.ndarray  # (N,) bool
    wall_time: float  # s
    simulated: float  # vehicle-seconds
    rms_thrust: np.ndarray | None = None  # (N,) over the 8 thrusters (N)


CHUNK = 500  # vehicles per task; results never depend on it (every run has its own seed)


def run_rng(seed: int, run: int) -> np.random.Generator:
    """Run ``run``'s own random stream: the same whichever chunk, process or machine runs it."""
    return np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(int(run),)))


@dataclass
class Draws:
    """Everything random about runs first … first+n−1: drag factors (4, n), wave phase (n,),
    measurement noise (n, K, 8) on [η, ν] (None without noise), held random force (n, K, 4)."""

    drag: np.ndarray
    phase: np.ndarray
    noise: np.ndarray | None
    rand: np.ndarray | None


def draw_runs(scn: Scenario, seed: int, first: int, n: int, spread: float, random_phase: bool) -> Draws:
    K = scn.n_samples
    nz = scn.sensors.noise
    sig = np.array([nz.position, nz.position, nz.depth, nz.heading, nz.velocity, nz.velocity, nz.velocity, nz.yaw_rate])
    dist = scn.disturbance
    d_rand = np.asarray(dist.forces()[3], dtype=float)
    noisy, has_rand = bool(np.any(sig > 0)), bool(np.any(d_rand != 0))
    drag, phase = np.empty((4, n)), np.empty(n)
    noise = np.empty((n, K, 8)) if noisy else None
    rand = np.empty((n, K, 4)) if has_rand else None
    factor = np.asarray(scn.drag_factor, dtype=float)
    for j in range(n):
        rng = run_rng(seed, first + j)
        drag[:, j] = factor * rng.uniform(1 - spread, 1 + spread, size=4)
        phase[j] = dist.sinusoid.phase + (rng.uniform(0, 2 * math.pi) if random_phase else 0.0)
        if noise is not None:  # as standard_normal((K, 8)) * sig, without the temporaries
            nj = noise[j]
            rng.standard_normal(out=nj)
            nj *= sig
        if rand is not None:  # uniform(-1, 1) is −1 + 2·random() (2·u is exact): the same numbers, 3× faster
            rj = rand[j]
            rng.random(out=rj)
            rj *= 2.0
            rj -= 1.0
            rj *= d_rand
    return Draws(drag, phase, noise, rand)


def _chunks(n: int, chunk: int) -> list[tuple[int, int]]:
    return [(i, min(chunk, n - i)) for i in range(0, n, chunk)]


_JOBS: list = []  # the chunks of a simulate_many call, inherited by forked workers (numpy path)


def _run_chunk(i: int) -> BatchResult:
    return simulate_batch(*_JOBS[i])


def run_chunk(vehicle, scn, mode, first, size, seed, spread, random_phase, gains=None, threads=1):
    """One chunk as a Dask task (module-level so that it pickles by reference)."""
    from sitl import kernel

    if kernel.enabled():
        import numba

        numba.set_num_threads(max(1, min(threads, numba.config.NUMBA_NUM_THREADS)))
    return simulate_batch(
        vehicle, scn, mode, size, seed=seed, spread=spread, random_phase=random_phase, first=first, gains=gains
    )


def concat(parts: list[BatchResult], wall: float) -> BatchResult:
    cat = np.concatenate
    thrust = None if any(r.rms_thrust is None for r in parts) else cat([r.rms_thrust for r in parts])
    return BatchResult(
        cat([r.rms_error for r in parts], axis=1),
        cat([r.rms_control for r in parts], axis=1),
        cat([r.saturated_fraction for r in parts]),
        cat([r.unstable for r in parts]),
        wall,
        sum(r.simulated for r in parts),
        thrust,
    )


def simulate_many(
    vehicle: VehicleConfig,
    scn: Scenario,
    mode: str,
    n: int,
    seed: int = 0,
    spread: float = 0.2,
    random_phase: bool = True,
    workers: int = 1,
    client=None,
    chunk: int = CHUNK,
    gains=None,
) -> BatchResult:
    """``n`` vehicles in chunks of ``chunk``: on a Dask ``client`` when given, else in this process
    (the kernel's threads, ``workers`` of them; or, on the numpy path, ``workers`` forked
    processes). Every run draws from its own seed, so the result is the same either way."""
    from sitl import kernel

    jobs = [(vehicle, scn, mode, size, seed, spread, random_phase, first, gains) for first, size in _chunks(n, chunk)]
    wall0 = time.perf_counter()
    if client is not None:
        futs = [
            client.submit(run_chunk, vehicle, scn, mode, first, size, seed, spread, random_phase, gains, pure=False)
            for first, size in _chunks(n, chunk)
        ]
        parts = client.gather(futs)
    elif kernel.enabled():
        import numba

        numba.set_num_threads(max(1, min(workers, numba.config.NUMBA_NUM_THREADS)))
        parts = [simulate_batch(*j) for j in jobs]
    elif workers > 1 and len(jobs) > 1:
        import multiprocessing as mp

        _JOBS[:] = jobs
        with mp.get_context("fork").Pool(min(workers, len(jobs))) as pool:
            parts = pool.map(_run_chunk, range(len(jobs)))
    else:
        parts = [simulate_batch(*j) for j in jobs]
    return concat(parts, time.perf_counter() - wall0)


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None):
    """A Dask client: on ``scheduler`` (tcp://HOST:PORT) when given, else on a LocalCluster of
    ``workers`` single-threaded processes (default one per core) on the loopback interface."""
    from dask.distributed import Client, LocalCluster

    if scheduler:
        with Client(scheduler, timeout="30s") as c:
            yield c
        return
    n = workers or os.cpu_count() or 1
    with (
        LocalCluster(
            n_workers=n,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            silence_logs=logging.ERROR,
        ) as cluster,
        Client(cluster) as c,
    ):
        yield c


def compile_reports(client=None) -> str:
    """The kernel's first-call report of this process, or of each Dask worker."""
    from sitl import kernel

    if client is None:
        return kernel.compile_report()
    reps = client.run(kernel.compile_report)
    return "\n".join(f"{addr}: {rep}" for addr, rep in sorted(reps.items()))


def simulate_batch(
    vehicle: VehicleConfig,
    scn: Scenario,
    mode: str,
    n: int,
    seed: int = 0,
    spread: float = 0.2,
    random_phase: bool = True,
    first: int = 0,
    gains=None,
) -> BatchResult:
    """Runs ``first`` … ``first+n−1`` (each with its own seed, :func:`run_rng`) as one batch: on
    the compiled kernel when it is enabled, else on the numpy reference."""
    from sitl import kernel

    wall0 = time.perf_counter()
    draws = draw_runs(scn, seed, first, n, spread, random_phase)
    gains = gains or scn.gains or vehicle.control.gains
    if kernel.enabled():
        stats, _ = kernel.run(vehicle, scn, mode, draws.drag, draws.phase, draws.noise, draws.rand, gains)
        c = kernel.core
        n_win = np.maximum(stats[:, c.S_NWIN], 1.0)
        max_err = stats[:, c.S_MAXERR]
        unstable = ~np.isfinite(max_err) | (max_err > UNSTABLE_ERROR) | (stats[:, c.S_FINITE] == 0.0)
        return BatchResult(
            np.sqrt(stats[:, c.S_E2 : c.S_E2 + 4] / n_win[:, None]).T,
            np.sqrt(stats[:, c.S_F2 : c.S_F2 + 4] / n_win[:, None]).T,
            stats[:, c.S_SAT] / n_win,
            unstable,
            time.perf_counter() - wall0,
            scn.duration * n,
            np.sqrt(stats[:, c.S_U2] / (8.0 * n_win)),
        )
    return _numpy_batch(vehicle, scn, mode, n, draws, gains, wall0)


def _numpy_batch(
    vehicle: VehicleConfig, scn: Scenario, mode: str, n: int, draws: Draws, gains, wall0: float
) -> BatchResult:
    """The reference: ControllerBank, Allocator and BatchPlant on (4, N) arrays."""
    p = vehicle.model
    bank = ControllerBank(p, gains, vehicle.control.bumpless_tau)
    alloc = vehicle.allocation.allocator()
    thr = ThrusterModel.from_vehicle(vehicle, scn.sitl.escs.spinup_tau_s)
    F_del = np.zeros((4, n))  # the body force the thrusters deliver (N, N·m)
    buoy = p.buoyancy if scn.buoyancy is None else scn.buoyancy
    plant = BatchPlant(p, draws.drag, buoy)
    ref = scn.reference.make()
    dist = scn.disturbance
    a, omega, c, _ = dist.forces()
    a_sin = np.asarray(a)
    phase = draws.phase
    d_const = np.asarray(c)[:, None]
    T, K, d = scn.period, scn.n_samples, scn.sensors.delay_samples
    t0w, t1w = scn.steady_state
    X = np.zeros((8, n))
    X[:4] = np.asarray(scn.reference.start)[:, None]
    sum_e2, sum_F2 = np.zeros((4, n)), np.zeros((4, n))
    sum_u2 = np.zeros(n)
    n_sat, n_win = np.zeros(n), 0
    max_err = np.zeros(n)
    st = bank.initial((4, n))
    F_lost = None
    history: deque = deque(maxlen=d + 1)
    with np.errstate(all="ignore"):
        for k in range(K):
            t = k * T
            eta, nu = X[:4].copy(), X[4:].copy()
            history.append((eta, nu))
            eta_m, nu_m = history[0]  # d samples ago (the first sample until then)
            if draws.noise is not None:
                eta_m = eta_m + draws.noise[:, k, :4].T
                nu_m = nu_m + draws.noise[:, k, 4:].T
            t_ref = t - d * T if scn.sensors.reference_at_measurement_time else t
            r, rd, rdd = (q[:, None] for q in ref(max(t_ref, 0.0)))
            inp = ControlInput(eta_m, nu_m, r, rd, rdd)
            if k == 0:
                st = bank.switch(st, Mode.parse(mode), inp)
            F, st = bank.step(st, inp, T, F_lost)
            res = alloc.allocate(F)
            F_lost = res.F_lost
            if t0w - 1e-9 <= t <= t1w + 1e-9:
                e = ref(t)[0][:, None] - eta
                e[3] = wrap_angle(e[3])
                sum_e2 += e * e
                sum_F2 += F * F
                sum_u2 += np.sum(res.u * res.u, axis=0)
                n_sat += res.saturated
                n_win += 1
                max_err = np.fmax(max_err, np.max(np.abs(e), axis=0))
            hold = res.F + d_const
            if draws.rand is not None:
                hold = hold + draws.rand[:, k, :].T
            if thr.tau <= 0.0:
                X = plant.advance(X, hold, t, T, scn.substeps, a_sin, omega, phase)
            else:  # thruster spin-up (sitl.thruster_model): the delivered force lags B·u, per substep
                F_ss, h = alloc.B @ thr.steady(res.u), T / scn.substeps
                for j in range(scn.substeps):
                    X = plant.advance(
                        X, lag_mean(F_del, F_ss, h, thr.tau) + hold - res.F, t + j * h, h, 1, a_sin, omega, phase
                    )
                    F_del = lag(F_del, F_ss, h, thr.tau)
    wall = time.perf_counter() - wall0
    n_win = max(n_win, 1)
    unstable = ~np.isfinite(max_err) | (max_err > UNSTABLE_ERROR) | ~np.all(np.isfinite(X), axis=0)
    return BatchResult(
        np.sqrt(sum_e2 / n_win),
        np.sqrt(sum_F2 / n_win),
        n_sat / n_win,
        unstable,
        wall,
        scn.duration * n,
        np.sqrt(sum_u2 / (8.0 * n_win)),
    )


def summarise(res: BatchResult, axes) -> dict:
    out: dict[str, dict[str, float] | int | float] = {}  # per axis {median, p95, max}, then the counts
    ok = ~res.unstable
    for axis in axes:
        i = AXIS_NAMES.index(axis)
        e = res.rms_error[i][ok] if ok.any() else np.array([np.nan])
        out[axis] = {"median": float(np.median(e)), "p95": float(np.percentile(e, 95)), "max": float(np.max(e))}
    out["runs"] = int(res.unstable.size)
    out["saturated_runs"] = int(np.sum(res.saturated_fraction > 0))
    out["unstable_runs"] = int(np.sum(res.unstable))
    out["vehicle_seconds_per_wall_second"] = res.simulated / res.wall_time
    return out


def main(
    vehicle: VehicleConfig,
    scenario: str,
    runs: int,
    seed: int = 0,
    delay: int | None = None,
    out: Path = Path("out/montecarlo"),
    spread: float = 0.2,
    controllers=("pd", "smc", "ismc"),
    plot: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
) -> int:
    """``workers``: LocalCluster processes (None: one per core; 0: in this process, on the
    kernel's threads); ``scheduler``: a Dask scheduler address instead of the LocalCluster."""
    if runs < 1:
        print("auv-sitl montecarlo: --runs must be >= 1", file=sys.stderr)
        return 2
    scn = load_scenario(scenario)
    if delay is not None:
        scn = replace(scn, sensors=replace(scn.sensors, delay_samples=delay))
    out.mkdir(parents=True, exist_ok=True)
    summary, errors = {}, {}
    local = workers == 0 and not scheduler
    with nullcontext(None) if local else dask_client(scheduler, workers) as client:
        for m in controllers:
            print(f"{scn.name}: {m} × {runs} vehicles …", file=sys.stderr, flush=True)
            res = simulate_many(
                vehicle, scn, m, runs, seed=seed, spread=spread, client=client, workers=os.cpu_count() or 1
            )
            summary[m] = summarise(res, scn.axes)
            errors[m] = {a: res.rms_error[AXIS_NAMES.index(a)][~res.unstable] for a in scn.axes}
            print(
                f"  {res.wall_time:.2f} s wall, {summary[m]['vehicle_seconds_per_wall_second']:,.0f} vehicle-s/s",
                file=sys.stderr,
            )
        print(compile_reports(client), file=sys.stderr)
    header = f"{'controller':<10} {'axis':<6} {'median':>10} {'p95':>10} {'max':>10}  saturated  unstable"
    print(
        f"Monte Carlo: {scn.name}, {runs} runs, drag ±{spread:.0%}, delay {scn.sensors.delay_samples} "
        f"sample(s), steady state {scn.steady_state[0]:g}-{scn.steady_state[1]:g} s (rms error, m or rad)"
    )
    print(header)
    for m, s in summary.items():
        for a in scn.axes:
            print(
                f"{m:<10} {a:<6} {s[a]['median']:10.3e} {s[a]['p95']:10.3e} {s[a]['max']:10.3e}  "
                f"{s['saturated_runs']:9d}  {s['unstable_runs']:8d}"
            )
    doc = {
        "scenario": scn.name,
        "runs": runs,
        "seed": seed,
        "drag_spread": spread,
        "delay_samples": scn.sensors.delay_samples,
        "steady_state": list(scn.steady_state),
        "controllers": summary,
    }
    path = out / f"{scn.name}.json"
    path.write_text(json.dumps(doc, indent=2), encoding="utf-8")
    if plot and any(len(v) for e in errors.values() for v in e.values()):
        from sitl.figures import montecarlo_plot

        montecarlo_plot(
            summary, errors, out / f"{scn.name}.png", f"{scn.name}: rms error over {runs} vehicles (whiskers 5-95 %)"
        )
    print(f"wrote {path}", file=sys.stderr)
    return 0
