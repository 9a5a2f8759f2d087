"""The batch kernel (sitl/kernel_batch.py): blocks of vehicles, their SIMD plant loop and its
exact fallback, and the Monte Carlo draws that feed it."""

import math
from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("numba")

from sitl import kernel  # noqa: E402
from sitl import kernel_batch as kb  # noqa: E402
from sitl import kernel_core as kc  # noqa: E402
from sitl.montecarlo import draw_runs, run_rng, simulate_batch  # noqa: E402
from sitl.scenario import NoiseSpec, load_scenario  # noqa: E402

MASS = np.array([219.8, 245.0, 260.0, 31.0])
KL = np.array([40.0, 45.0, 60.0, 12.0])
KQ = np.array([80.0, 90.0, 120.0, 20.0])
A_SIN = np.array([10.0, 10.0, 0.0, 0.0])


def _block_state(rng, L):
    """A block's work array with its constants and a varied state; lane 3 turns at 30 rad/s (the
    angle moves 0.15 rad per half step: beyond the Taylor branch, so the exact path is taken)."""
    W = np.zeros(kc.NW * L)
    for q in range(L):
        kc.plant_coeffs(MASS, KL * (1 + 0.1 * q), KQ, A_SIN, W, L, q)
    for i in range(8):
        W[(kc.W_X + i) * L : (kc.W_X + i + 1) * L] = rng.uniform(-0.5, 0.5, L)
    W[(kc.W_X + 7) * L + 3] = 30.0
    psi, th = W[(kc.W_X + 3) * L : (kc.W_X + 4) * L], rng.uniform(0, 2 * math.pi, L)
    W[kc.W_CP * L : (kc.W_CP + 1) * L], W[kc.W_SP * L : (kc.W_SP + 1) * L] = np.cos(psi), np.sin(psi)
    W[kc.W_WS * L : (kc.W_WS + 1) * L], W[kc.W_WC * L : (kc.W_WC + 1) * L] = np.sin(th), np.cos(th)
    for i in range(4):
        W[(kc.W_F + i) * L : (kc.W_F + i + 1) * L] = rng.uniform(-50, 50, L)
    return W


def test_simd_block_steps_each_lane_as_the_single_vehicle_step():
    L, h, n_sub, omega = kb.LANES, 0.01, 10, 0.13 * 2 * math.pi
    rc, rs = math.cos(omega * h / 2), math.sin(omega * h / 2)
    W = _block_state(np.random.default_rng(7), L)

    def alone(q, exact):  # lane q on the one-lane path, step by step
        w1 = np.array([W[r * L + q] for r in range(kc.NW)])
        for _ in range(n_sub):
            kc.rk4_lane(exact, w1, 1, 0, h, rc, rs, True)
        return w1[: kc.W_F]

    one = [alone(q, True) for q in range(L)]
    # the fast lane is one where Taylor-only rotations would be wrong: the fallback must run
    assert np.max(np.abs(alone(3, False) - one[3])) > 1e-9
    kb.advance_lanes(W, L, h, n_sub, rc, rs, True)
    block = W[: kc.W_F * L].reshape(kc.W_F, L).T
    for q in range(L):
        np.testing.assert_allclose(block[q], one[q], rtol=1e-14, atol=1e-14, err_msg=f"lane {q}")


def _scenario():
    noise = NoiseSpec(position=0.01, depth=0.005, heading=0.002, velocity=0.005, yaw_rate=0.001)
    scn = load_scenario("study-horizontal")
    scn = replace(scn, duration=8.0, steady_state=(4.0, 8.0), gains=None)
    scn = replace(scn, sensors=replace(scn.sensors, delay_samples=1, noise=noise))
    return replace(scn, sitl=replace(scn.sitl, escs=replace(scn.sitl.escs, spinup_tau_s=0.1)))


@pytest.mark.parametrize("mode", ["smc", "ismc"])
def test_a_vehicle_gives_the_same_figures_in_any_block_position(vehicle, mode):
    # noise, delay and thruster lag: every per-lane path of the block; run k alone (a block of
    # spare lanes) and at two positions of larger batches gives the same figures, bit for bit
    scn = _scenario()
    whole = simulate_batch(vehicle, scn, mode, 2 * kb.LANES + 5, seed=11)
    for first in (kb.LANES + 2, 2 * kb.LANES + 4):
        alone = simulate_batch(vehicle, scn, mode, 1, seed=11, first=first)
        for f in ("rms_error", "rms_control", "saturated_fraction", "rms_thrust"):
            got, want = getattr(alone, f), getattr(whole, f)
            want = want[..., first : first + 1]
            np.testing.assert_array_equal(got, want, err_msg=f)
    assert np.all(np.isfinite(whole.rms_error)) and not whole.unstable.any()


@pytest.mark.parametrize("mode", ["pd", "ismc"])
def test_a_block_of_one_is_a_lane_of_a_block(vehicle, mode):
    # the traced single run (run_serial: each vehicle a block of one lane) and a block of LANES
    # are one compiled loop at two widths. LLVM fuses multiply-adds differently in the SIMD and
    # the straight code, so they agree to rounding (a few 1e-14 relative after the closed loop
    # has carried it 8 s), saturation and mode exactly
    scn = _scenario()
    n = kb.LANES + 3  # a full block and one with spare lanes
    d = draw_runs(scn, 9, 0, n, 0.2, True)
    one, tr_one = kernel.run(vehicle, scn, mode, d.drag, d.phase, d.noise, d.rand, vehicle.control.gains, True)
    P, stats, trace, _ = kernel.pack(vehicle, scn, mode, d.drag, d.phase, d.noise, d.rand, vehicle.control.gains, True)
    kb.run_batch_serial(P, stats, trace, True)
    assert np.all(one[:, kc.S_NWIN] > 0) and np.all(one[:, kc.S_FINITE] == 1.0)
    assert np.any(tr_one[:, :, kc.T_SAT] != 0.0) and len(set(tr_one[:, :, kc.T_MODE].ravel().tolist())) == 1
    np.testing.assert_allclose(one, stats, rtol=1e-12, atol=0)
    np.testing.assert_allclose(tr_one, trace, rtol=1e-12, atol=1e-10)
    np.testing.assert_array_equal(tr_one[:, :, kc.T_SAT :], trace[:, :, kc.T_SAT :])


def test_draws_are_the_per_call_numbers(vehicle):
    # draw_runs fills in place (random(out=), standard_normal(out=)); the numbers must be those of
    # uniform(-1, 1, (K, 4)) * d and standard_normal((K, 8)) * sig drawn run by run, exactly
    scn = _scenario()
    K, first, n = scn.n_samples, 5, 4
    d = draw_runs(scn, 3, first, n, 0.2, True)
    nz = scn.sensors.noise
    sig = np.array([nz.position, nz.position, nz.depth, nz.heading, nz.velocity, nz.velocity, nz.velocity, nz.yaw_rate])
    d_rand = np.asarray(scn.disturbance.forces()[3], dtype=float)
    assert np.any(d_rand != 0) and d.noise is not None and d.rand is not None
    for j in range(n):
        rng = run_rng(3, first + j)
        drag = np.asarray(scn.drag_factor) * rng.uniform(0.8, 1.2, size=4)
        phase = scn.disturbance.sinusoid.phase + rng.uniform(0, 2 * math.pi)
        np.testing.assert_array_equal(d.drag[:, j], drag)
        assert d.phase[j] == phase
        np.testing.assert_array_equal(d.noise[j], rng.standard_normal((K, 8)) * sig)
        np.testing.assert_array_equal(d.rand[j], rng.uniform(-1.0, 1.0, size=(K, 4)) * d_rand)


def test_vectorisable_tanh_is_within_a_few_ulp_of_libm():
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-1, 1, 20000) * s for s in (1e-9, 1e-3, 0.1, 0.125, 0.3, 1.0, 3.0, 10.0, 30.0)])
    x = np.concatenate([x, [0.0, 0.125, -0.125, 0.12499999999999999, 19.999, 20.0, 40.0, 1e300, np.inf, -np.inf]])
    got = np.array([kc.tanh_v(v) for v in x])
    want = np.tanh(x)
    np.testing.assert_allclose(got, want, rtol=1e-15, atol=4e-16)
    assert math.isnan(kc.tanh_v(math.nan))
