"""The soak's bookkeeping (sitl/soak.py) on made-up logs: overruns from the newest cycle-log row,
failsafes counted from arming on, growth per simulated hour."""

import os
import signal
import subprocess
import sys
import time
from types import SimpleNamespace

import pytest

from sitl.soak import (
    FAILSAFE_RE,
    Sample,
    failsafes_after_arm,
    format_table,
    growth_per_hour,
    last_overruns,
    overrun_times,
)
from sitl.stallprobe import attribute, parse


def row(t_h, rss):
    return Sample(t_h, rss, 40.0, 18, 15, 0, 0, 0.0, 1.0, 0.1, 0.2)


def test_growth_per_hour_skips_the_first_interval_and_fits_the_rest():
    rows = [row(1, 80.0), row(2, 50.0), row(3, 50.5), row(4, 51.0)]
    assert growth_per_hour(rows, "rss_daemon_mb") == pytest.approx(0.5)
    assert growth_per_hour(rows[:2], "rss_daemon_mb") is None


def test_last_overruns_reads_the_newest_complete_row(tmp_path):
    (tmp_path / "cycles-1.csv").write_text(
        "t,overruns,x\n" + "".join(f"{k},{k // 10},1\n" for k in range(5000)) + "5000,9"
    )  # a row cut by the writer
    assert last_overruns(tmp_path) == 499
    assert last_overruns(tmp_path / "nothing") == 0


def test_failsafes_are_counted_from_arming_on():
    lines = [
        "WARNING autopilot: failsafe gyro_stale: no fresh gyro sample -> surface",  # start-up: not counted
        "WARNING autopilot: armed by mavlink scripted-gcs 255/190",
        "WARNING autopilot: failsafe pressure_stale: no fresh pressure sample -> surface",
        "WARNING autopilot: failsafe pressure_stale cleared",
    ]
    assert failsafes_after_arm(SimpleNamespace(lines=lines)) == 1
    assert FAILSAFE_RE.search(lines[0]).group(1, 2) == ("gyro_stale", "surface")


def test_the_table_has_a_row_per_sample():
    text = format_table([row(0.5, 50.0), row(1.0, 50.1)])
    assert len(text.splitlines()) == 3 and "RSS d (MB)" in text and "50.10" in text


def test_overrun_times_one_per_overrun_after_arming_across_logs(tmp_path):
    (tmp_path / "cycles-20261215-000000-000.csv").write_text("t,overruns\n1.0,2\n1.1,3\n1.2,3\n")
    (tmp_path / "cycles-20261215-000000-001.csv").write_text("t,overruns\n1.3,5\n1.4,5\n1.5,6\n1.6,")
    assert overrun_times(tmp_path, after=2) == [1.1, 1.3, 1.3, 1.5]  # 2 counted before arming
    assert overrun_times(tmp_path, after=6) == []


def test_overruns_in_a_machine_stall_are_told_from_the_daemons_own():
    gaps = [(100.0, 0.03), (220.1, 0.06)]  # (end, length), s real
    machine, own = attribute([99.99, 100.1, 220.05, 150.0, 100.3], gaps)
    assert machine == [99.99, 100.1, 220.05] and own == [150.0, 100.3]
    assert parse("GAP 100.0000 0.0300") == (100.0, 0.03)
    assert parse("PROBE SCHED_FIFO 90") is None and parse("GAP x y") is None


def test_the_probe_reports_a_stall_it_was_put_through():
    p = subprocess.Popen([sys.executable, "-m", "sitl.stallprobe"], stdout=subprocess.PIPE, text=True)
    try:
        assert p.stdout.readline().startswith("PROBE ")
        time.sleep(0.2)
        os.kill(p.pid, signal.SIGSTOP)
        t0 = time.monotonic()
        time.sleep(0.08)
        os.kill(p.pid, signal.SIGCONT)
        t1 = time.monotonic()
        gap = None
        while gap is None or gap[0] <= t0:  # the first gap that ends after the stop
            gap = parse(p.stdout.readline())
            assert gap is not None or p.poll() is None
    finally:
        p.terminate()
        p.wait(5)
    end, length = gap
    assert length >= 0.07 and end - length <= t0 + 0.01 and end >= t1 - 0.01
