"""The periodic schedule: drift-free deadlines, lateness, overruns; and the CSV cycle log."""

import asyncio
import csv
import time

from autopilot.daemon.clock import ManualClock, ScaledClock
from autopilot.daemon.cyclelog import COLUMNS, CycleLog
from autopilot.daemon.loop import Schedule


def test_deadlines_do_not_drift_and_overruns_skip():
    clock = ManualClock(100.0)
    sched = Schedule(clock, 0.1)
    starts = []

    def cycle(late):
        starts.append(clock.now())
        if len(starts) == 5:
            clock.t += 0.35  # a slow cycle: 3 deadlines missed
        if len(starts) == 10:
            sched.stop()

    asyncio.run(sched.run(cycle))
    ks = [round((t - 100.0) / 0.1, 6) for t in starts]
    assert ks[:5] == [0, 1, 2, 3, 4]
    # the slow cycle ended at 100.75: deadlines 5 and 6 are skipped (no catch-up burst), the
    # late cycle for deadline 7 runs at once, and the schedule is back on the k·T grid after it
    assert ks[5] == 7.5
    assert ks[6:] == [8, 9, 10, 11]
    assert sched.overruns == 2


def test_scaled_clock_runs_faster():
    c = ScaledClock(10.0)
    t0, w0 = c.now(), time.monotonic()
    time.sleep(0.05)
    assert (c.now() - t0) / (time.monotonic() - w0) > 8


def test_cycle_log_writes_flushes_and_rotates(tmp_path):
    log = CycleLog(tmp_path, rotate_bytes=10_000, keep=3, flush_interval=0.05)
    log.start()
    row = [0.0] * len(COLUMNS)
    for i in range(600):
        row[0] = float(i)
        log.write(tuple(row))
        if i % 100 == 0:
            time.sleep(0.1)
    time.sleep(0.3)
    files = sorted(tmp_path.glob("cycles-*.csv"))
    assert files, "nothing written"
    # flushed while running: the rows are on disk before close
    on_disk = sum(max(0, len(f.read_text().splitlines()) - 1) for f in files)
    assert on_disk > 0
    log.close()
    files = sorted(tmp_path.glob("cycles-*.csv"))
    assert 1 < len(files) <= 3  # rotated, oldest removed
    with files[-1].open() as f:
        r = list(csv.reader(f))
    assert r[0] == COLUMNS
    assert log.dropped == 0 and log.errors == 0


def test_cycle_log_never_blocks_when_full(tmp_path):
    log = CycleLog(tmp_path, maxsize=10)  # not started: nobody drains
    t0 = time.perf_counter()
    for _ in range(1000):
        log.write((0.0,))
    assert time.perf_counter() - t0 < 1.0
    assert log.dropped == 990
