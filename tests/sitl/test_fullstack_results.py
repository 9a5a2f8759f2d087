"""The honest full-stack figures of sitl.fullstack_results on logs whose answers are known."""

import numpy as np
import pytest

from sitl.fullstack_results import Phase, format_table, phase_table


def logs():
    t = np.arange(0.0, 20.0, 0.1)
    n = t.size
    rng = np.random.default_rng(1)
    truth = {"t": t, "x": 0.1 * t, "y": np.zeros(n), "z": np.ones(n), "psi": np.zeros(n)}
    err = rng.normal(0.0, 0.002, n)  # the estimate's error, σ 2 mm
    cyc = {
        "t": t,
        "eta_x": truth["x"] + err,
        "eta_y": np.zeros(n),
        "eta_z": np.ones(n) + 0.001,
        "eta_psi": np.zeros(n),
        "eta_r_x": truth["x"] + 0.003,
        "eta_r_y": np.zeros(n),
        "eta_r_z": np.ones(n),
        "eta_r_psi": np.zeros(n),
        "F_u": np.full(n, 3.0),
        "F_v": np.zeros(n),
        "F_w": np.full(n, -4.0),
        "F_r": np.zeros(n),
        "saturated": (np.arange(n) % 10 == 0).astype(float),
        "sigma_x": np.full(n, 0.002),
        "sigma_y": np.full(n, 0.001),
        "sigma_z": np.full(n, 0.0002),
        "sigma_psi": np.full(n, 0.001),
        "delay_dvl": np.linspace(0.1, 0.2, n),
        "delay_gyro": np.full(n, 0.02),
        "delay_pressure": np.full(n, np.nan),
    }
    for i in range(1, 9):
        cyc[f"thrust{i}"] = np.ones(n)
    return cyc, truth


def test_phase_has_force_saturation_errors_consistency_and_delays():
    cyc, truth = logs()
    (r,) = phase_table(cyc, truth, [Phase("ismc", 0.0, 20.0)])
    assert r["rms_force"]["surge"] == pytest.approx(3.0) and r["rms_force"]["heave"] == pytest.approx(4.0)
    assert r["saturated_fraction"] == pytest.approx(0.1, abs=0.01)
    assert r["estimate_error"]["surge"] == pytest.approx(0.002, rel=0.3)
    assert r["estimate_error"]["heave"] == pytest.approx(0.001)
    assert r["tracking_error"]["surge"] == pytest.approx(0.0036, rel=0.3)  # est − ref = err − 3 mm
    assert r["within_3sigma"]["surge"] > 0.95
    assert r["within_3sigma"]["heave"] == 0.0  # 1 mm off with σ 0.2 mm: inconsistent, and said so
    assert r["delay_s"]["dvl"]["p50"] == pytest.approx(0.175, abs=0.01)
    assert r["delay_s"]["gyro"]["p95"] == pytest.approx(0.02) and "pressure" not in r["delay_s"]
    table = format_table([r])
    assert "sat %" in table and "10.0" in table


def test_old_logs_without_estimator_columns_still_evaluate():
    cyc, truth = logs()
    for k in [k for k in cyc if k.startswith(("sigma_", "delay_", "eta_")) and not k.startswith("eta_r")]:
        del cyc[k]
    (r,) = phase_table(cyc, truth, [Phase("pd", 0.0, 20.0)])
    assert r["estimate_error"]["surge"] is None and r["within_3sigma"]["yaw"] is None and r["delay_s"] == {}
    assert "pd" in format_table([r])


def test_frontier_figure_from_results(tmp_path):
    import json

    from sitl.frontier import figure, load

    cyc, truth = logs()
    pairs = []
    for om in (0.5, 1.0):
        rows = phase_table(cyc, truth, [Phase(c, 0.0, 20.0) for c in ("pd", "smc", "ismc")])
        p = tmp_path / f"r{om}.json"
        p.write_text(json.dumps({"phases": rows}))
        pairs.append(f"{om}={p}")
    data = load(pairs)
    assert list(data) == [0.5, 1.0] and set(data[1.0]) == {"pd", "smc", "ismc"}
    out = figure(data, tmp_path / "f.png", "test")
    assert out.stat().st_size > 10_000


def test_results_state_where_the_gains_depart_from_the_papers():
    """Issue 9: a run that does not fly the paper's printed gains says so in results.json (the
    paper-* scenarios fly, per axis, a margin above the measured frontier instead of the printed 0.5)."""
    import json

    from sitl.fullstack_results import gains_statement
    from sitl.scenario import load_scenario

    st = json.loads(json.dumps(gains_statement(load_scenario("paper-horizontal").gains)))
    assert set(st["departs_from_paper"]) == {"smc.omega", "ismc.omega"}
    assert st["departs_from_paper"]["ismc.omega"] == {"flown": [2.5, 1.5, 2.5, 0.5], "paper": [0.5, 0.5, 0.5, 0.5]}
    assert st["flown"]["ismc"]["k_sw"] == [5.0, 5.0, 5.0, 0.5] and "docs/gains.md" in st["why"]
    printed = gains_statement(load_scenario("study-horizontal").gains)
    assert printed["departs_from_paper"] == {} and "why" not in printed


def test_phase_says_how_long_the_delay_guard_flew_widened_and_how_wide():
    cyc, truth = logs()
    cyc["widened"] = (cyc["t"] < 5.0).astype(float)  # the first quarter of the phase
    for c, w in zip(("omega_u", "omega_v", "omega_w", "omega_r"), (2.5, 1.5, 2.5, 0.5), strict=True):
        cyc[c] = np.where(cyc["widened"] > 0, 4.0 * w, w)
    (r,) = phase_table(cyc, truth, [Phase("ismc", 0.0, 20.0)])
    assert r["widened_fraction"] == pytest.approx(0.25, abs=0.01)
    assert r["omega_flown"] == {"surge": 10.0, "sway": 6.0, "heave": 10.0, "yaw": 2.0}
    del cyc["widened"]
    (old,) = phase_table(cyc, truth, [Phase("ismc", 0.0, 20.0)])
    assert old["widened_fraction"] is None and old["omega_flown"] is None
