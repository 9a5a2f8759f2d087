"""Closed-loop regression of the Section 5.1 study: ordering and bounds per controller."""

import numpy as np
import pytest

from sitl.scenario import load_scenario
from sitl.study import simulate


@pytest.fixture(scope="module")
def results(vehicle):
    out = {}
    for name in ("study-horizontal", "study-heave-step"):
        scn = load_scenario(name)
        out[name] = {m: simulate(vehicle, scn, m).rms(*scn.steady_state) for m in ("pd", "smc", "ismc")}
    return out


def test_horizontal_ordering(results):
    r = results["study-horizontal"]
    for axis in ("surge", "sway"):
        e = {m: r[m][axis]["rms_error"] for m in r}
        assert e["ismc"] < e["smc"] < e["pd"], (axis, e)


def test_heave_ordering_and_bias(results):
    r = results["study-heave-step"]
    e = {m: r[m]["heave"]["rms_error"] for m in r}
    assert e["ismc"] < e["smc"] < e["pd"], e
    # SMC keeps a steady offset under the buoyancy bias; ISMC's integral removes it
    assert abs(r["smc"]["heave"]["mean_error"]) > 5 * abs(r["ismc"]["heave"]["mean_error"])


def test_regression_bounds(results):
    # generous bounds around today's figures (×3): a change that breaks a law shows up here
    bounds = {"pd": 1.3e-2, "smc": 1.5e-3, "ismc": 1.0e-3}
    for m, b in bounds.items():
        assert results["study-horizontal"][m]["surge"]["rms_error"] < b
        assert results["study-heave-step"][m]["heave"]["rms_error"] < b
        assert results["study-heave-step"][m]["heave"]["rms_control"] < 30.0


def test_seed_reproducible_and_seed_matters(vehicle):
    scn = load_scenario("study-horizontal")
    a = simulate(vehicle, scn, "ismc", seed=7)
    b = simulate(vehicle, scn, "ismc", seed=7)
    c = simulate(vehicle, scn, "ismc", seed=8)
    np.testing.assert_array_equal(a.eta, b.eta)
    assert not np.array_equal(a.eta, c.eta)


def test_paper_gains_with_delay_fall_into_limit_cycle(vehicle):
    # the sampled-loop check says ρ = 1.32 for the paper's ISMC with one sample of delay;
    # the nonlinear simulation agrees: thrusters end up saturated most of the time
    from dataclasses import replace

    scn = load_scenario("study-heave-step")
    late = replace(scn, sensors=replace(scn.sensors, delay_samples=1), duration=40.0, steady_state=(20.0, 40.0))
    tr = simulate(vehicle, late, "ismc")
    w = tr.window(20, 40)
    assert tr.saturated[w].mean() > 0.5
    good = replace(late, gains=None)  # the vehicle file's retuned gains
    tr2 = simulate(vehicle, good, "ismc")
    assert tr2.saturated[w].mean() < 0.05
    assert tr2.rms(20, 40)["heave"]["rms_error"] < 0.01
