"""The EKF of autopilot.estimation against the RK4 truth plant (sitl.plant).

Multi-rate, late sensors as on the vehicle: FOG 100 Hz, DVL velocity 8 Hz arriving 75 ms late
(so out of order with the FOG), DVL position 5 Hz, pressure 10 Hz. The truth plant is driven
by a known thrust profile (the filter's input) plus a constant force bias and a white-ish
random force of the intensity the filter assumes.
"""

import math

import numpy as np
import pytest

from autopilot.estimation import EstimatorParams, StateEstimator, StatePredictor
from autopilot.estimation.process import ProcessModel
from autopilot.model.dynamics import body_acceleration, wrap_angle
from sitl.plant import PlantCoeffs, advance

H = 0.01  # s, plant step and sensor grid
CFG = EstimatorParams()
BIAS = np.array([3.0, -2.0, -4.0, 0.3])  # N, N·m: the constant force the model does not know


def thrust(t):
    """A known delivered force that turns the vehicle (ψ varies) and moves it (N, N·m)."""
    return (20.0 * math.sin(0.3 * t), 15.0 * math.cos(0.2 * t), 5.0 * math.sin(0.25 * t), 3.0 * math.sin(0.15 * t))


def fly(
    params, seed, duration=20.0, *, order="arrival", dvl_out=None, spikes=(), depth_step=None, cfg=CFG, pos_drift=0.0
):
    """Run the plant and the filter side by side. Returns dict of arrays (t, truth, est, P)
    sampled every 0.1 s, and the filter."""
    rng = np.random.default_rng(seed)
    c = PlantCoeffs.from_params(params)
    est = StateEstimator(params, cfg)
    x = (0.0, 0.0, 2.0, 0.3, 0.0, 0.0, 0.0, 0.0)
    est.reset(0.0, eta=x[:4], sigma=(0.01, 0.01, 0.01, 0.01, 0.05, 0.05, 0.05, 0.01, 10, 10, 10, 2))
    sig_w = np.asarray(CFG.force_noise) / math.sqrt(H)  # white force of PSD force_noise²
    pending = []  # (arrival time, seq, call)
    rows = {"t": [], "truth": [], "eta": [], "nu": [], "P": []}
    n = int(round(duration / H))
    seq = 0
    pos_err = np.zeros(2)  # the DVL position report's own random-walk error (m)
    for k in range(n):
        t = k * H
        eta, nu = np.array(x[:4]), np.array(x[4:])

        # -- sensors at t (their timestamp), arriving after their latency
        def push(lat, fn, *args, t=t, **kw):
            nonlocal seq
            seq += 1
            pending.append((t + lat, seq, fn, (t, *args), kw))

        push(0.002, est.on_gyro, rate=nu[3] + CFG.gyro_rate * rng.standard_normal())
        dvl_ok = dvl_out is None or not (dvl_out[0] <= t < dvl_out[1])
        if k % 13 == 0 and dvl_ok:  # ≈ 8 Hz
            vel = nu[:3] + CFG.dvl_velocity * rng.standard_normal(3)
            for ts, kind, val in spikes:
                if kind == "velocity" and abs(t - ts) < H / 2:
                    vel = vel + val
            push(0.075, est.on_velocity, *vel)
        if k % 20 == 0 and dvl_ok:  # 5 Hz
            if pos_drift > 0:
                pos_err += pos_drift * math.sqrt(0.2) * rng.standard_normal(2)
            push(0.075, est.on_position, *(eta[:2] + pos_err + CFG.dvl_position * rng.standard_normal(2)))
        if k % 10 == 5:  # 10 Hz
            z = eta[2] + CFG.depth * rng.standard_normal()
            for ts, kind, val in spikes:
                if kind == "depth" and abs(t - ts) < H / 2:
                    z += val
            if depth_step is not None and t >= depth_step[0]:
                z += depth_step[1]
            push(0.03, est.on_pressure, z)
        # -- deliver what has arrived by now
        if order == "arrival":  # as they arrive: DVL samples land behind later FOG samples
            pending.sort(key=lambda q: (q[0], q[1]))
            while pending and pending[0][0] <= t + 1e-12:
                _, _, fn, args, kw = pending.pop(0)
                fn(*args, **kw)
        else:  # "timestamp": every sample at once, at its own time (no latency, nothing late)
            for _, _, fn, args, kw in pending:
                fn(*args, **kw)
            pending.clear()
        F = thrust(t)
        est.on_thrust(t, F)
        if k % 10 == 0:
            e = est.estimate(t)
            rows["t"].append(t)
            rows["truth"].append(np.array(x))
            rows["eta"].append(e.eta)
            rows["nu"].append(e.nu)
            rows["P"].append(e.P[:8, :8])
        Fp = np.asarray(F) + BIAS + sig_w * rng.standard_normal(4)
        x = advance(x, tuple(Fp.tolist()), c, t, H, 1)
    # the end: what is still on its way arrives (in the same order rule)
    for _, _, fn, args, kw in sorted(pending, key=lambda q: (q[0], q[1]) if order == "arrival" else (q[3][0], q[1])):
        fn(*args, **kw)
    out = {k: np.array(v) for k, v in rows.items()}
    out["end"] = est.estimate(n * H)
    return out, est


def _err(run):
    e = np.concatenate([run["eta"], run["nu"]], axis=1) - run["truth"]
    e[:, 3] = wrap_angle(e[:, 3])
    return e


def test_process_model_is_the_controller_model(vehicle):
    p = vehicle.model
    pm = ProcessModel(p)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x = rng.normal(size=14) * [1, 1, 1, 1, 0.3, 0.3, 0.3, 0.2, 5, 5, 5, 1, 0.1, 0.1]
        F = rng.normal(size=4) * 30
        nu_dot = body_acceleration(p, x[4:8], F + x[8:12])
        np.testing.assert_allclose(pm.f(x, F)[4:8], nu_dot, rtol=1e-12, atol=1e-12)
        # the Jacobian against central differences
        A = pm.jacobian(x)
        num = np.zeros((14, 14))
        for j in range(14):
            dx = np.zeros(14)
            dx[j] = 1e-6
            num[:, j] = (np.array(pm.f(x + dx, F)) - np.array(pm.f(x - dx, F))) / 2e-6
        np.testing.assert_allclose(A, num, atol=1e-6)


@pytest.fixture(scope="module")
def monte_carlo(vehicle):
    return [fly(vehicle.model, seed)[0] for seed in range(12)]


def test_unbiased_over_seeds(monte_carlo):
    e = np.stack([_err(r)[20:] for r in monte_carlo])  # after the first 2 s
    sig = np.sqrt(np.stack([np.diagonal(r["P"][20:], axis1=1, axis2=2) for r in monte_carlo]))
    mean = e.mean(axis=(0, 1))
    rms_sigma = np.sqrt((sig**2).mean(axis=(0, 1)))
    # the mean error over runs and time is a small fraction of the filter's own σ
    assert np.all(np.abs(mean) < 0.35 * rms_sigma), (mean, rms_sigma)


def test_consistent_by_nees(monte_carlo):
    nees = []
    for r in monte_carlo:
        e = _err(r)
        for k in range(20, len(e)):
            nees.append(e[k] @ np.linalg.solve(r["P"][k], e[k]))
    nees = np.array(nees)
    # 8 dof (η, ν): the average normalised estimation error squared is 8 for a consistent
    # filter; runs and samples are correlated, so a loose band, but both ways
    assert 4.0 < nees.mean() < 12.0, nees.mean()
    # and the errors within 3σ per axis in ≥ 95 % of samples (issue 9's within_3sigma)
    for r in monte_carlo:
        e = _err(r)[20:]
        s = np.sqrt(np.diagonal(r["P"][20:], axis1=1, axis2=2))
        assert np.mean(np.abs(e[:, :4]) <= 3 * s[:, :4]) >= 0.95


def test_position_error_does_not_drift(monte_carlo):
    # the DVL position report (σ 5 cm) bounds the horizontal error; depth stays at mm level
    e = np.stack([_err(r) for r in monte_carlo])
    assert np.sqrt(np.mean(e[:, 100:, :2] ** 2)) < 0.05
    assert np.sqrt(np.mean(e[:, 20:, 2] ** 2)) < 0.005


def test_late_and_out_of_order_samples_give_the_time_ordered_answer(vehicle):
    # the same samples delivered as they arrive (DVL 75 ms behind the FOG, replayed) and all in
    # timestamp order (no replay): the same estimate. Every FOG sample fused on its own here,
    # so that both runs fuse exactly the same measurements.
    from dataclasses import replace

    cfg = replace(CFG, gyro_batch=0.0)
    a, ea = fly(vehicle.model, 5, duration=5.0, order="arrival", cfg=cfg)
    b, eb = fly(vehicle.model, 5, duration=5.0, order="timestamp", cfg=cfg)
    assert ea.replays > 10 and eb.replays == 0
    for q in ("eta", "nu", "bias", "P"):
        np.testing.assert_allclose(getattr(a["end"], q), getattr(b["end"], q), atol=1e-9, err_msg=q)
    assert ea.too_late == 0 and ea.fused == eb.fused and sum(ea.fused.values()) > 600


def test_fog_batches_lose_nothing_that_matters(vehicle):
    # FOG samples averaged over 50 ms against every sample fused on its own, same data: pose and
    # linear velocity agree to a few % of σ; the yaw rate is a little less sharp (in this
    # harness the yaw torque noise is white and strong), by well under 1.5×
    from dataclasses import replace

    a, _ = fly(vehicle.model, 6, duration=8.0, order="timestamp")
    b, _ = fly(vehicle.model, 6, duration=8.0, order="timestamp", cfg=replace(CFG, gyro_batch=0.0))
    d = np.concatenate([a["eta"] - b["eta"], a["nu"] - b["nu"]], axis=1)[10:]
    s = np.sqrt(np.diagonal(b["P"], axis1=1, axis2=2))[10:]
    assert np.all(np.sqrt(np.mean((d[:, :7] / s[:, :7]) ** 2, axis=0)) < 0.1)
    ea, eb = _err(a)[10:, 7], _err(b)[10:, 7]
    assert np.sqrt(np.mean(ea**2)) < 1.5 * np.sqrt(np.mean(eb**2))


def test_sample_older_than_the_horizon_is_refused_and_counted(vehicle):
    est = StateEstimator(vehicle.model, CFG)
    est.reset(0.0)
    for k in range(100):
        est.on_gyro(0.01 * k, rate=0.0)
    est.estimate(0.99)
    assert not est.on_pressure(0.99 - CFG.horizon - 0.2, 1.0)
    assert est.too_late == 1
    assert not est.on_velocity(0.5, float("nan"), 0.0, 0.0)
    assert not est.on_velocity(0.5, 0.0, 0.0, 0.0, valid=False)
    assert est.invalid["velocity"] == 2


def test_outliers_rejected_by_chi_square(vehicle):
    spikes = ((3.05, "depth", 1.0), (4.05, "depth", -0.5), (3.51, "velocity", np.array([1.0, 0.0, 0.0])))
    clean, ec = fly(vehicle.model, 9, duration=6.0)
    bad, eb = fly(vehicle.model, 9, duration=6.0, spikes=spikes)
    assert eb.rejected["depth"] == ec.rejected["depth"] + 2
    assert eb.rejected["velocity"] == ec.rejected["velocity"] + 1
    # the estimate is the one without the spikes, to well below the sensors' noise (a rejected
    # sample is one good sample fewer, nothing more)
    assert np.max(np.abs(bad["eta"] - clean["eta"])) < 0.5 * CFG.depth
    assert np.max(np.abs(bad["nu"] - clean["nu"])) < 0.5 * CFG.dvl_velocity


def test_a_real_depth_jump_is_reacquired(vehicle):
    run, est = fly(vehicle.model, 4, duration=8.0, depth_step=(3.0, 0.4))
    assert est.rejected["depth"] >= CFG.reacquire - 1
    err = run["eta"][-1, 2] - (run["truth"][-1, 2] + 0.4)  # the sensor's new level is believed
    assert abs(err) < 0.02


def test_sigma_grows_while_the_dvl_is_out_and_shrinks_after(vehicle):
    run, _ = fly(vehicle.model, 2, duration=16.0, dvl_out=(5.0, 11.0))
    t = run["t"]
    sx = np.sqrt(run["P"][:, 0, 0])
    su = np.sqrt(run["P"][:, 4, 4])
    i4, i10, i14 = (int(np.argmin(np.abs(t - q))) for q in (4.5, 10.9, 14.0))
    assert sx[i10] > 2 * sx[i4] and su[i10] > 2 * su[i4]
    assert sx[i14] < 0.7 * sx[i10]
    e = _err(run)
    s = np.sqrt(np.diagonal(run["P"], axis1=1, axis2=2))
    assert np.mean(np.abs(e[20:, :2]) <= 3 * s[20:, :2]) >= 0.95


def test_predictor_knows_the_state_when_the_force_acts(vehicle):
    # with the filter's estimate at t and the forces to come, the prediction at t + 0.2 s is
    # closer to the truth then than the estimate at t is
    p = vehicle.model
    c = PlantCoeffs.from_params(p)
    est = StateEstimator(p, CFG)
    x = (0.0, 0.0, 2.0, 0.0, 0.2, -0.1, 0.05, 0.05)
    est.reset(0.0, eta=x[:4], nu=x[4:], bias=BIAS, sigma=[1e-3] * 8 + [0.1] * 4)
    for k in range(20):
        est.on_thrust(0.01 * k * 10, (80.0, -60.0, 40.0, 10.0))
    truth = x
    for k in range(20):
        truth = advance(truth, tuple((np.array((80.0, -60.0, 40.0, 10.0)) + BIAS).tolist()), c, 0.01 * k, 0.01, 1)
    eta_p, nu_p = StatePredictor(est).predict(0.2)
    e0 = est.estimate(0.0)
    err_pred = np.abs(np.concatenate([eta_p, nu_p]) - np.array(truth))
    err_late = np.abs(np.concatenate([e0.eta, e0.nu]) - np.array(truth))
    assert np.all(err_pred < 1e-4)
    assert np.max(err_late) > 100 * np.max(err_pred)


def test_future_stamped_sample_refused_and_heading_wrapped(vehicle):
    est = StateEstimator(vehicle.model, CFG)
    est.reset(0.0, eta=(0.0, 0.0, 1.0, 3.1))
    assert est.on_pressure(5.0, 1.0)  # queued; a clock fault: 5 s ahead of the estimate below
    est.on_thrust(0.0, (0.0, 0.0, 0.0, 20.0))  # turns the vehicle through ±π
    e = est.estimate(0.1)
    assert est.future == 1 and est.fused["depth"] == 0
    assert est.t < 1.0  # the filter did not jump to 5 s
    for k in range(1, 40):
        est.on_gyro(0.1 * k, rate=0.3)
    e = est.estimate(4.0)
    assert -math.pi <= e.eta[3] < math.pi
    assert -math.pi <= StatePredictor(est).predict(4.5)[0][3] < math.pi


def test_back_dated_thrust_is_re_propagated(vehicle):
    # a force reported late (its time of action already in the fused past) changes the
    # estimate as if it had been known in time
    def run(late: bool):
        est = StateEstimator(vehicle.model, CFG)
        est.reset(0.0)
        if not late:
            est.on_thrust(0.7, (100.0, 0.0, 0.0, 0.0))
        for k in range(1, 11):
            est.on_pressure(0.1 * k, 0.0)
            est.estimate(0.1 * k)
        if late:  # within the horizon: 0.3 s back
            est.on_thrust(0.7, (100.0, 0.0, 0.0, 0.0))
            assert est.late_inputs == 0
            est.on_thrust(0.2, (0.0, 0.0, 0.0, 0.0))  # beyond it: counted, cannot be undone
            assert est.late_inputs == 1
            est.on_thrust(0.7, (100.0, 0.0, 0.0, 0.0))  # the same force again: no change
        return est.estimate(1.0)

    a, b = run(False), run(True)
    assert a.nu[0] > 0.05
    np.testing.assert_allclose(b.nu, a.nu, atol=1e-12)
    np.testing.assert_allclose(b.eta, a.eta, atol=1e-12)


def test_drifting_dvl_position_report_stays_within_3_sigma(vehicle):
    # the DVL's dead-reckoned position wanders off (random walk, 2 cm/√s here so that 60 s
    # show it); a filter that took its error for white noise would claim far too small a σ
    from dataclasses import replace

    run, _ = fly(vehicle.model, 8, duration=60.0, pos_drift=0.02, cfg=replace(CFG, position_drift=0.02))
    e = _err(run)[50:]
    s = np.sqrt(np.diagonal(run["P"][50:], axis1=1, axis2=2))
    assert np.mean(np.abs(e[:, :2]) <= 3 * s[:, :2]) >= 0.95


def test_delta_angle_fog_is_its_mean_rate(vehicle):
    # a FOG in delta-angle mode (Δψ over dt) gives what the rate mode gives at mid-interval
    from dataclasses import replace

    cfg = replace(CFG, gyro_batch=0.0)
    a, b = StateEstimator(vehicle.model, cfg), StateEstimator(vehicle.model, cfg)
    for e in (a, b):
        e.reset(0.0)
        e.on_thrust(0.0, (0.0, 0.0, 0.0, 5.0))
    for k in range(1, 51):
        t = 0.01 * k
        a.on_gyro(t, delta_angle=0.2 * 0.01, dt=0.01)
        b.on_gyro(t - 0.005, rate=0.2)
    ea, eb = a.estimate(0.5), b.estimate(0.5)
    np.testing.assert_allclose(ea.nu, eb.nu, atol=1e-12)
    assert ea.nu[3] == pytest.approx(0.2, abs=0.01)
    assert not a.on_gyro(0.6, delta_angle=0.01, dt=0.0)  # no interval: not a measurement
    assert a.invalid["gyro"] == 1


def test_dvl_figure_of_merit_weights_the_sample(vehicle):
    # the same velocity reading moves the estimate less when the DVL says it is poor
    def after(fom):
        est = StateEstimator(vehicle.model, CFG)
        est.reset(0.0)
        est.on_velocity(0.1, 0.05, 0.0, 0.0, fom=fom)
        return est.estimate(0.1)

    good, poor = after(float("nan")), after(0.1)
    assert 0 < poor.nu[0] < 0.5 * good.nu[0]
    assert poor.P[4, 4] > good.P[4, 4]


def test_without_any_sensor_the_filter_keeps_up_and_sigma_grows(vehicle):
    # every sensor out for 100 s: each estimate propagates at most a horizon (not the whole
    # gap), and σ of the position grows
    est = StateEstimator(vehicle.model, CFG)
    est.reset(0.0)
    est.on_pressure(0.05, 0.0)
    s0 = est.estimate(0.1).sigma_eta
    calls = []
    real = est.model.step_cov
    est.model.step_cov = lambda *a: calls.append(1) or real(*a)
    for k in range(2, 1001):
        calls.clear()
        e = est.estimate(0.1 * k)
        assert len(calls) <= 2 * math.ceil(CFG.horizon / CFG.max_step) + 2
    assert est.t >= 100.0 - CFG.horizon
    assert np.all(e.sigma_eta[:3] > 10 * s0[:3])
    assert est.on_pressure(99.9, 0.0) and est.estimate(100.0).sigma_eta[2] < 0.01  # and it recovers


def test_reported_dvl_std_is_the_drift_not_white_noise(vehicle):
    # The A50's position report carries a std that grows as √t since its reset: the 1σ of its
    # accumulated drift, which the filter's p state already carries. Counted again as white
    # noise (3 cm here against a 1 mm floor) it made the filter ignore the report and integrate
    # the noisy DVL velocity instead (issue 9: sway tracking). With p modelled the report
    # weighs the same whatever std it states; without p (position_drift 0) the std still counts.
    from dataclasses import replace

    def after(cfg, std):
        est = StateEstimator(vehicle.model, cfg)
        est.reset(0.0, sigma=(0.01, 0.01, 0.01, 1e-3, 0.01, 0.01, 0.01, 1e-3, 10, 10, 10, 2))
        est.on_position(0.1, 0.01, -0.01, std=std)
        return est.estimate(0.1)

    cfg = replace(CFG, dvl_position=0.001, position_drift=0.002)
    quiet, loud = after(cfg, math.nan), after(cfg, 0.03)
    np.testing.assert_allclose(loud.eta, quiet.eta, atol=1e-12)
    assert loud.eta[0] == pytest.approx(0.01, abs=1e-3)  # the report is believed to its 1 mm
    assert loud.eta[1] == pytest.approx(-0.01, abs=1e-3)
    white = replace(cfg, position_drift=0.0)
    assert abs(after(white, 0.03).eta[0]) < 0.5 * abs(after(white, math.nan).eta[0])


def test_a_late_read_position_report_weighs_by_the_rate_per_axis(vehicle):
    # A report the host reads late is stamped late and is off by the rate times the delay. At
    # 0.1 m/s in surge and none in sway, position_timing 0.1 s makes the surge component 1 cm
    # uncertain and leaves sway at its 1 mm: without it, at speedup 10, SMC chattered in surge.
    from dataclasses import replace

    def after(timing):
        cfg = replace(CFG, dvl_position=0.001, position_drift=0.002, position_timing=timing)
        est = StateEstimator(vehicle.model, cfg)
        est.reset(0.0, nu=(0.1, 0.0, 0.0, 0.0), sigma=(5e-3, 5e-3, 0.01, 1e-3, 1e-3, 1e-3, 1e-3, 1e-3, 1, 1, 1, 1))
        est.on_thrust(0.0, (vehicle.model.k_u * 0.1 + vehicle.model.k_uu * 0.01, 0.0, 0.0, 0.0))
        est.estimate(0.1)
        x0 = est.state_at(0.1)
        est.on_position(0.1, x0[0] + 0.005, x0[1] + 0.005)
        e = est.estimate(0.1)
        return e.eta[0] - x0[0], e.eta[1] - x0[1]

    dx0, dy0 = after(0.0)
    dx1, dy1 = after(0.1)
    assert dx0 == pytest.approx(0.005, abs=5e-4) and dy0 == pytest.approx(0.005, abs=5e-4)
    assert dx1 < 0.5 * dx0  # surge: the report now weighs at ~1 cm
    assert dy1 == pytest.approx(dy0, rel=0.05)  # sway: unchanged
    with pytest.raises(ValueError, match="position_timing"):
        EstimatorParams(position_timing=-0.1)
