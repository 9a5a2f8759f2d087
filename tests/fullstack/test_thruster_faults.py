"""A thruster fails mid-flight, through the whole stack: detected from its ESC status, taken out
of the allocation in the same cycle, and the vehicle keeps station on the seven others.

Each run is a real ``auv-sitl run`` (70 s simulated) at speedup 10 by default; on a loaded host
set ``AUV_FULLSTACK_SPEEDUP=1`` (the stuck thruster's detection bound scales with the sped-up
clock's floor, 0.1 s of real time; a dead one's does not: its siblings prove it silent).
"""

import json
import os
import subprocess
import sys

import pytest

from tests.conftest import ROOT

pytestmark = pytest.mark.slow
SPEEDUP = float(os.environ.get("AUV_FULLSTACK_SPEEDUP", "10"))


@pytest.mark.parametrize(
    "scenario",
    [
        "fault-thruster-dead",
        "fault-thruster-dead-vectored",
        "fault-thruster-dead-heave",
        "fault-thruster-stuck",
    ],
)
def test_thruster_fault_is_reallocated_and_station_kept(tmp_path, scenario):
    p = subprocess.run(
        [
            sys.executable,
            "-m",
            "sitl",
            "run",
            "--scenario",
            scenario,
            "--speedup",
            str(SPEEDUP),
            "--out",
            str(tmp_path),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=900,
    )
    out = p.stdout + p.stderr
    assert p.returncode == 0, out[-3000:]
    res = json.loads((tmp_path / "results.json").read_text())
    (f,) = res["faults"]
    assert f["detected"] and f["reallocated"] and f["stayed_armed"], f
    assert f["dofs_lost"] == []
    # a dead ESC among reporting siblings is silent after 2.5 of its periods once a quorum of the others
    # delivered 3 statuses since its last (health: no real-time floor; measured 0.27-0.41 s at 10x and 5x),
    # bounded here with room for a loaded machine's polls. A stuck thruster fails two statuses after its
    # command leaves its speed at the delay its siblings follow at (health's rpm lag check, no floor;
    # measured 0.61-1.1 s at 10x, as soon as the command left the stuck speed); under a command chattering
    # around the stuck speed only once its rpm stays flat while the command moves (the latency window,
    # ESC_FLOOR_REAL = 0.1 s real on a sped-up clock, + 0.5 s + fault_time; measured 1.9 s at 10x once)
    # The health check judges the statuses the daemon has read: a daemon that reads late (both
    # cores busy: the FOG, whose own latency is 2 ms, read 0.40 s late at p95 in a loaded run with
    # 265 overruns, and a dead heave ESC was failed at 0.97 s) detects that much later. The bound
    # adds the flight's own read lateness, the FOG's p95 delay; on an idle machine that is ~0.03 s.
    late = max(p["delay_s"]["gyro"]["p95"] for p in res["phases"] if "gyro" in p.get("delay_s", {}))
    if f["fault"] == "thruster_stuck":
        bound = max(0.3, 0.1 * SPEEDUP) + 2.5 + late
    else:
        bound = 0.8 + late
    assert f["detection_time"] < bound, (f, late)
    assert f["within_3x_pre_fault_rms"], f["truth_error"]
