"""Gain validation: positivity, Hurwitz, and the sampled-loop check with delay."""

from dataclasses import replace

import numpy as np
import pytest

from autopilot.control.gains import GainSet, ISMCGains, PDGains, SMCGains
from autopilot.control.sampled import check_sampled, closed_loop_matrix, validate_sampled
from autopilot.errors import ConfigError, GainError

PAPER = GainSet(PDGains(), SMCGains(), ISMCGains())


@pytest.mark.parametrize(
    "cls,name,bad,key",
    [
        (ISMCGains, "k_i", (4, 4, -1, 0.5), "ismc.k_i[2]"),
        (ISMCGains, "k_d", (1, 0, 1, 1), "ismc.k_d[1]"),
        (SMCGains, "lam", (4, 4, 4, 0), "smc.lam[3]"),
        (SMCGains, "omega", (0.5, float("nan"), 0.5, 0.5), "smc.omega[1]"),
        (PDGains, "k_v", (4, 4, 4), "pd.k_v"),
    ],
)
def test_bad_gain_named(cls, name, bad, key):
    with pytest.raises(GainError) as ei:
        cls(**{name: bad})
    assert ei.value.key == key
    assert key in str(ei.value)
    assert isinstance(ei.value, ConfigError) and isinstance(ei.value, ValueError)


def test_unknown_switching_rejected():
    with pytest.raises(GainError, match="switching"):
        SMCGains(switching="bang-bang")


def test_paper_gains_stable_without_delay():
    reps = validate_sampled(PAPER, 0.1, 0)
    # values of the independent analysis in shared/notes/control-findings.md
    assert max(reps["smc"].rho[:3]) == pytest.approx(0.69, abs=0.01)
    assert max(reps["ismc"].rho[:3]) == pytest.approx(0.87, abs=0.01)
    assert all(r.ok for r in reps.values())


def test_paper_gains_rejected_with_one_sample_delay():
    assert max(check_sampled("smc", PAPER.smc, 0.1, 1).rho) == pytest.approx(1.30, abs=0.01)
    assert max(check_sampled("ismc", PAPER.ismc, 0.1, 1).rho) == pytest.approx(1.32, abs=0.01)
    with pytest.raises(GainError, match="unstable") as ei:
        validate_sampled(PAPER, 0.1, 1)
    assert ei.value.key == "smc.k_sw"
    assert "boundary layer" in str(ei.value)


def test_configured_gains_pass_with_delay(vehicle):
    reps = vehicle.control.validate_gains()
    assert all(r.margin > 0.02 for r in reps.values())


def test_sampled_matrix_matches_simulated_error_recursion():
    # iterate the scalar loop the matrix describes and compare the growth with ρ
    import numpy as np

    Ke, Kv, Ki, T, d = 20.0, 14.0, 40.0, 0.1, 1
    A = closed_loop_matrix(Ke, Kv, Ki, T, d)
    x = np.zeros(A.shape[0])
    x[0] = 1.0
    x[3] = 1.0  # the delayed copy starts equal to the current error, like hist
    e, ed, I, hist = 1.0, 0.0, 0.0, [(1.0, 0.0)] * d
    for _ in range(30):
        em, edm = hist[0] if d else (e, ed)
        I = I + T * em
        a = Ke * em + Kv * edm + Ki * I
        hist = hist[1:] + [(e, ed)] if d else hist
        e, ed = e + T * ed - 0.5 * T * T * a, ed - T * a
        x = A @ x
    assert x[0] == pytest.approx(e, rel=1e-9, abs=1e-9)
    assert x[1] == pytest.approx(ed, rel=1e-9, abs=1e-9)


# ---- measured (fractional) delay, in seconds ----------------------------------------------


def _simulate_delayed_loop(Ke, Kv, Ki, T, n, f, steps):
    """Exact time-domain run of ë = −a with a_k (from the error n samples old) acting from
    kT + fT to (k+1)T + fT: integrated piecewise, independent of closed_loop_matrix."""
    e, ed, integ = 1.0, 0.0, 0.0
    hist = [(1.0, 0.0)] * (n + 1)  # (e, ė) at k, k−1, … (the start: at rest at e = 1)
    a_prev = Ke * 1.0  # a_{−1}: the law's output on the resting history (I = 0)
    out = []
    for _ in range(steps):
        hist = [(e, ed)] + hist[:n]
        em, edm = hist[n]
        integ += T * em
        a = Ke * em + Kv * edm + Ki * integ
        for acc, dur in ((a_prev, f * T), (a, (1 - f) * T)):
            e, ed = e + dur * ed - 0.5 * dur * dur * acc, ed - dur * acc
        a_prev = a
        out.append(e)
    return np.array(out)


@pytest.mark.parametrize("d", [0.0, 0.4, 1.0, 1.7, 2.5])
def test_fractional_delay_matrix_matches_time_domain(d):
    from autopilot.control.sampled import split_delay

    Ke, Kv, Ki, T = 20.0, 14.0, 40.0, 0.1
    n, f = split_delay(d)
    ref = _simulate_delayed_loop(Ke, Kv, Ki, T, n, f, 40)
    A = closed_loop_matrix(Ke, Kv, Ki, T, d)
    x = np.zeros(A.shape[0])
    x[0] = 1.0
    x[3::2] = 1.0  # every delayed copy of e starts at 1 (ė copies 0), like the reference run
    mine = []
    for _ in range(40):
        x = A @ x
        mine.append(x[0])
    np.testing.assert_allclose(np.array(mine), ref, rtol=1e-9, atol=1e-12)
    rho = max(abs(np.linalg.eigvals(A)))
    # and the run decays or grows at the rate ρ the check reports
    growth_ref = (np.max(np.abs(ref[-10:])) / np.max(np.abs(ref[-30:-20]))) ** (1 / 20)
    assert growth_ref == pytest.approx(rho, rel=0.03)


def test_fractional_delay_is_continuous_and_monotone_between_whole_samples(vehicle):
    g = vehicle.control.gains.ismc
    rho = [max(check_sampled("ismc", g, 0.1, d).rho[:3]) for d in (1.0, 1.25, 1.5, 1.75, 1.999999, 2.0)]
    assert rho[-2] == pytest.approx(rho[-1], abs=1e-4)
    assert all(a < b for a, b in zip(rho[:-2], rho[1:-1], strict=True))


def test_measured_delay_in_seconds_flags_gains_the_configured_delay_passes(vehicle):
    # the flown gains (Ω = 1.5) pass at the configured one sample, not at the measured ~170 ms
    gs, T = vehicle.control.gains, vehicle.control.period
    assert all(r.ok for r in validate_sampled(gs, T, 1).values())
    rep = check_sampled("ismc", gs.ismc, T, delay_s=0.17)
    assert rep.delay == pytest.approx(1.7) and rep.delay_s == pytest.approx(0.17)
    assert not rep.ok and "170 ms" in rep.describe()
    with pytest.raises(GainError, match="unstable"):
        validate_sampled(gs, T, delay_s=0.2)
    with pytest.raises(ValueError):
        check_sampled("ismc", gs.ismc, T, 1, delay_s=0.1)  # both: ambiguous
    with pytest.raises(ValueError):
        check_sampled("ismc", gs.ismc, T, delay_s=float("nan"))


def test_the_issues_gains_at_two_samples_match_the_issue(vehicle):
    # issue 9 measured the gains flown then (Ω 2.5): SMC ρ 1.04, ISMC 1.08 at two samples. The
    # vehicle file now flies, per axis, a margin above the frontier Ω 1.5 (docs/gains.md): surge
    # and heave 2.5, sway 1.5, whose sway needs the predictor more: 1.12 / 1.15 at two samples
    # without it (surge and heave as the issue's 1.04 / 1.08)
    gs = vehicle.control.gains
    wide = (2.5, 2.5, 2.5, 0.5)
    assert max(check_sampled("smc", replace(gs.smc, omega=wide), 0.1, 2).rho) == pytest.approx(1.04, abs=0.01)
    assert max(check_sampled("ismc", replace(gs.ismc, omega=wide), 0.1, 2).rho) == pytest.approx(1.08, abs=0.01)
    assert gs.smc.omega == gs.ismc.omega == (2.5, 1.5, 2.5, 0.5)
    smc, ismc = check_sampled("smc", gs.smc, 0.1, 2).rho, check_sampled("ismc", gs.ismc, 0.1, 2).rho
    assert smc[1] == pytest.approx(1.12, abs=0.01) and ismc[1] == pytest.approx(1.15, abs=0.01)
    assert smc[0] == pytest.approx(1.04, abs=0.01) and ismc[2] == pytest.approx(1.08, abs=0.01)


# ---- the state predictor in front of the law ----------------------------------------------


def test_predictor_restores_the_delay_free_loop_for_the_flown_gains(vehicle):
    # flown gains (Ω = 1.5) at d = 2: SMC ρ 1.12 and ISMC 1.15 without; with the predictor the
    # delay-free values (surge, sway, heave)
    gs = vehicle.control.gains
    for name in ("smc", "ismc"):
        g = getattr(gs, name)
        late = check_sampled(name, g, 0.1, 2).rho[:3]
        pred = check_sampled(name, g, 0.1, 2, predicted=True).rho[:3]
        free = check_sampled(name, g, 0.1, 0).rho[:3]
        assert max(late) > 1.0
        np.testing.assert_allclose(pred, free, atol=1e-6)


def test_predictor_matrix_is_the_predictor_not_a_shortcut():
    from autopilot.control.sampled import predictor_loop_matrix, spectral_radius, spectral_radius_predicted

    Ke, Kv, Ki, T = 20.0, 14.0, 40.0, 0.1  # the paper's ISMC in surge (Ω 0.5)
    free = spectral_radius(Ke, Kv, Ki, T, 0)
    assert spectral_radius_predicted(Ke, Kv, Ki, T, 2) == pytest.approx(free, abs=1e-6)
    assert spectral_radius_predicted(Ke, Kv, Ki, T, 0, 0) == pytest.approx(free, abs=1e-9)
    # a predictor that assumes the wrong delay does not restore the loop
    assert spectral_radius_predicted(Ke, Kv, Ki, T, 2, 1) > free + 0.05
    assert spectral_radius_predicted(Ke, Kv, Ki, T, 2, 3) > free + 0.05
    # iterate the matrix and an explicit run of the predictor loop side by side
    A = predictor_loop_matrix(Ke, Kv, Ki, T, 2)
    Phi, Gam = np.array([[1, T], [0, 1]]), np.array([0.5 * T * T, T])
    x = np.array([1.0, 0.0])
    hist = [x.copy(), x.copy(), x.copy()]  # x(k), x(k−1), x(k−2)
    a_hist = [0.0, 0.0]  # a_{k−1}, a_{k−2}
    integ = 0.0
    z = np.zeros(A.shape[0])
    z[0], z[3], z[5] = 1.0, 1.0, 1.0
    for _ in range(25):
        xm = hist[2]
        xh = Phi @ Phi @ xm - Phi @ Gam * a_hist[1] - Gam * a_hist[0]
        integ += T * xh[0]
        a = Ke * xh[0] + Kv * xh[1] + Ki * integ
        x = Phi @ x - Gam * a
        hist = [x.copy()] + hist[:2]
        a_hist = [a, a_hist[0]]
        z = A @ z
        assert z[0] == pytest.approx(x[0], abs=1e-12) and z[1] == pytest.approx(x[1], abs=1e-12)


def test_paper_gains_pass_the_check_with_the_predictor():
    # Section 5.1's printed gains (k_sw 5, Ω 0.5): refused at d = 2 without, pass with
    with pytest.raises(GainError):
        validate_sampled(PAPER, 0.1, 2)
    reps = validate_sampled(PAPER, 0.1, 2, predicted=True)
    assert max(reps["smc"].rho[:3]) == pytest.approx(0.69, abs=0.01)
    assert max(reps["ismc"].rho[:3]) == pytest.approx(0.87, abs=0.01)
