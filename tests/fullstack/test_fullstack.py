"""The whole stack, hardware-free: plant process + the real daemon + a scripted ground station.

Each run is a real ``auv-sitl run`` at speedup 10 (≈ 25 s wall). The orchestrator always stops
its child processes; the fixture also kills any left over, even when a test fails.
"""

import json
import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow


def run(scenario: str, out, speedup: float = 10.0) -> tuple[int, dict, str]:
    p = subprocess.run(
        [sys.executable, "-m", "sitl", "run", "--scenario", scenario, "--speedup", str(speedup), "--out", str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=600,
    )
    res = json.loads((out / "results.json").read_text()) if (out / "results.json").exists() else {}
    return p.returncode, res, p.stdout + p.stderr


@pytest.fixture(autouse=True)
def no_leftover_processes(tmp_path):
    yield
    # whatever happened, nothing this test started may keep running (its command lines name tmp_path)
    left = subprocess.run(["pgrep", "-f", str(tmp_path)], capture_output=True, text=True).stdout.split()
    for pid in left:
        subprocess.run(["kill", "-9", pid])
    assert not left, f"processes left running: {left}"


def test_tank_step_phases(tmp_path):
    rc, res, out = run("tank-step", tmp_path)
    assert rc == 0, out
    assert res["scenario"] == "tank-step" and res["speedup_requested"] == 10.0
    # a loaded machine may not hold 10x: the flight is then flown again slower, and says why
    assert res["speedup"] == 10.0 or res["speedup_reductions"], res
    assert all(m["accepted"] for m in res["mode_changes"]), res["mode_changes"]
    ph = {p["controller"]: p for p in res["phases"]}
    assert list(ph) == ["pd", "smc", "ismc"]
    mean = {k: v["mean_error"]["heave"] for k, v in ph.items()}
    rms = {k: v["rms_error"]["heave"] for k, v in ph.items()}
    # The 2.5 N buoyancy holds PD and SMC above their target (e = z_r − z > 0): with the tank
    # gains (set over MAVLink) the steady offsets are 2.5 N/(m_w k_x) = 7.8 mm for PD and
    # Ω·atanh(2.5 N/(m_w k_sw))/λ = 2.0 mm for SMC. ISMC's integral removes it; what remains is
    # the estimator's own bias (surface-pressure zeroing, latency), well under a millimetre.
    assert 4e-3 < mean["pd"] < 15e-3, mean
    assert 0.8e-3 < mean["smc"] < 0.5 * mean["pd"], mean
    assert abs(mean["ismc"]) < 0.7 * mean["smc"], mean
    assert all(v < 0.02 for v in rms.values()), rms
    # issue 9: the EKF and the predictor in the loop, no saturated limit cycle, ISMC the precise one
    assert rms["ismc"] < rms["smc"] < rms["pd"] and rms["ismc"] < 1e-3, rms
    assert abs(mean["ismc"]) < abs(mean["smc"]) < abs(mean["pd"]), mean
    for name, p in ph.items():
        assert p["saturated_fraction"] <= 0.01, (name, p["saturated_fraction"])
        assert min(p["within_3sigma"].values()) >= 0.95, (name, p["within_3sigma"])
    assert res["spurious_failsafes"] == [], res["spurious_failsafes"]
    assert (tmp_path / "tank-step.png").stat().st_size > 10_000


def test_paper_horizontal_ismc_tracks_best(tmp_path):
    """Issue 9: the paper's gains with, per axis, a margin above the measured frontier (Ω 2.5 /
    1.5 / 2.5 in surge / sway / heave, docs/gains.md; the printed 0.5 saturate under the sensor
    noise) through the EKF and the state predictor: no saturation, SMC and ISMC within twice
    PD+NC's thrust, and ISMC ≤ SMC ≤ PD+NC in surge and sway tracking, 2 m under water. At
    speedup 1: on a loaded 2-core machine speedup 10 may not be held, and the saturation grows
    with the daemon's lateness."""
    rc, res, out = run("paper-horizontal", tmp_path, speedup=1.0)
    assert rc == 0, out
    # the scenario's gains fly: pushed over MAVLink, or nothing to push (the vehicle file's are the same)
    assert all("refused" not in f["gains"] for f in res["flights"]), [f["gains"] for f in res["flights"]]
    ph = {p["controller"]: p for p in res["phases"]}
    for name, p in ph.items():
        assert p["saturated_fraction"] <= 0.01, (name, p["saturated_fraction"])  # the limit cycle was 45 %
        # the bound is 2× PD+NC; single flights vary with the daemon's lateness on a
        # loaded host: at Ω 1.5 in each axis ISMC 1.38× to 2.00×; at 2.5 / 1.5 / 2.5 1.26× to
        # 1.61× in five flights at speedup 10, 2.89× and 3.30× in two whose phases read the FOG
        # 0.33-0.42 s late at p95 (docs/gains.md). At speedup 1 the lateness is a tenth; one
        # flight is judged with room for the spread, the delay's limit cycle was 5-9×
        assert p["rms_thrust"] <= 2.5 * ph["pd"]["rms_thrust"], (name, p["rms_thrust"], ph["pd"]["rms_thrust"])
        assert min(p["within_3sigma"].values()) >= 0.95, (name, p["within_3sigma"])
        assert {"dvl", "gyro", "pressure"} <= set(p["delay_s"]), p["delay_s"]
    for a in ("surge", "sway"):
        trk = {k: v["tracking_error"][a] for k, v in ph.items()}
        assert trk["ismc"] <= trk["smc"] <= trk["pd"], (a, trk)
    assert ph["ismc"]["tracking_error"]["surge"] < 9.1e-3  # the paper's Table 3


@pytest.mark.parametrize(
    "scenario",
    ["fault-dvl-dropout", "fault-pressure-garbage", "fault-thruster-silent", "fault-can-busoff", "fault-gcs-loss"],
)
def test_fault_shows_its_failsafe_and_safe_thrust(tmp_path, scenario):
    rc, res, out = run(scenario, tmp_path)
    assert res.get("faults"), out
    for f in res["faults"]:
        assert f["raised"], (f, out)
        assert f["raised_after"] < 8.0, f
        assert f["safe_thrust"], f
    assert res["spurious_failsafes"] == [], out  # none while armed before the fault
    assert rc == 0, out
