"""The vectorised Monte Carlo: agrees with single runs, flags saturation and instability."""

from dataclasses import replace

import numpy as np
import pytest

from sitl.montecarlo import simulate_batch, summarise
from sitl.scenario import load_scenario
from sitl.study import simulate


def short(name, **kw):
    scn = load_scenario(name)
    return replace(scn, duration=40.0, steady_state=(20.0, 40.0), **kw)


def test_batch_statistics_match_single_runs(vehicle):
    scn = short("study-heave-step")
    res = simulate_batch(vehicle, scn, "ismc", 20, seed=3, spread=0.0, random_phase=False)
    single = simulate(vehicle, scn, "ismc").rms(20.0, 40.0)["heave"]["rms_error"]
    med = float(np.median(res.rms_error[2]))
    # different random-force draws, same statistics: within 30 % of one another
    assert med == pytest.approx(single, rel=0.3)
    assert not res.unstable.any() and res.saturated_fraction.max() == 0.0
    s = summarise(res, ["heave"])
    assert s["runs"] == 20 and s["unstable_runs"] == 0
    assert s["heave"]["median"] <= s["heave"]["p95"] <= s["heave"]["max"]


def test_paper_gains_with_delay_saturate_in_every_run(vehicle):
    scn = short("study-heave-step")
    late = replace(scn, sensors=replace(scn.sensors, delay_samples=1))
    res = simulate_batch(vehicle, late, "ismc", 10, seed=1)
    assert np.all(res.saturated_fraction > 0.5)
    good = simulate_batch(vehicle, replace(late, gains=None), "ismc", 10, seed=1)
    assert np.all(good.saturated_fraction < 0.05)


def test_seeds_are_reproducible(vehicle):
    scn = short("study-horizontal")
    a = simulate_batch(vehicle, scn, "smc", 4, seed=9)
    b = simulate_batch(vehicle, scn, "smc", 4, seed=9)
    np.testing.assert_array_equal(a.rms_error, b.rms_error)


def test_results_do_not_depend_on_the_number_of_workers(vehicle):
    from sitl.montecarlo import simulate_many

    scn = replace(short("study-heave-step"), duration=6.0, steady_state=(3.0, 6.0))
    one = simulate_many(vehicle, scn, "ismc", 520, seed=4, workers=1)  # chunks of 500 + 20
    two = simulate_many(vehicle, scn, "ismc", 520, seed=4, workers=2)
    assert one.rms_error.shape == (4, 520)
    np.testing.assert_array_equal(one.rms_error, two.rms_error)
    np.testing.assert_array_equal(one.unstable, two.unstable)
