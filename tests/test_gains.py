"""Gain validation: positivity, Hurwitz, and the sampled-loop check with delay."""

import pytest

from autopilot.control.gains import GainSet, ISMCGains, PDGains, SMCGains
from autopilot.control.sampled import check_sampled, closed_loop_matrix, validate_sampled
from autopilot.errors import ConfigError, GainError

PAPER = GainSet(PDGains(), SMCGains(), ISMCGains())


@pytest.mark.parametrize("cls,name,bad,key", [
    (ISMCGains, "k_i", (4, 4, -1, 0.5), "ismc.k_i[2]"),
    (ISMCGains, "k_d", (1, 0, 1, 1), "ismc.k_d[1]"),
    (SMCGains, "lam", (4, 4, 4, 0), "smc.lam[3]"),
    (SMCGains, "omega", (0.5, float("nan"), 0.5, 0.5), "smc.omega[1]"),
    (PDGains, "k_v", (4, 4, 4), "pd.k_v"),
])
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
