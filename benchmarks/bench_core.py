"""Speed of the simulation core (figures for the closing notes; never asserted in tests).

- one 150 s heave-step run (ISMC, study setting): × real time, one core;
- Monte Carlo batch at N = 1000: vehicle-seconds simulated per wall second.
"""

from __future__ import annotations

import statistics
import time
from pathlib import Path

from autopilot.config import load_vehicle
from sitl.montecarlo import simulate_batch, simulate_many
from sitl.scenario import load_scenario
from sitl.study import simulate

ROOT = Path(__file__).resolve().parent.parent


def main() -> None:
    v = load_vehicle(ROOT / "config" / "cyclops.yaml")
    scn = load_scenario("study-heave-step")
    times = []
    for _ in range(5):
        t0 = time.perf_counter()
        simulate(v, scn, "ismc")
        times.append(time.perf_counter() - t0)
    best, med = min(times), statistics.median(times)
    print(f"single 150 s heave run (ISMC): best {best:.3f} s = {scn.duration / best:,.0f}x real time, "
          f"median {med:.3f} s = {scn.duration / med:,.0f}x  (target >= 1,000x)")
    for m in ("pd", "ismc"):
        res = simulate_batch(v, scn, m, 1000, seed=1)
        print(f"batch N=1000 {m}, one vectorised batch, one core: {res.wall_time:.2f} s for "
              f"{res.simulated:,.0f} vehicle-s = {res.simulated / res.wall_time:,.0f} vehicle-s/s  (target >= 100,000)")
        res = simulate_many(v, scn, m, 1000, seed=1, workers=2)
        print(f"batch N=1000 {m}, 2 chunks of 500 on 2 processes: {res.wall_time:.2f} s = "
              f"{res.simulated / res.wall_time:,.0f} vehicle-s/s")


if __name__ == "__main__":
    main()
