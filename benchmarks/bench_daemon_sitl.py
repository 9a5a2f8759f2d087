"""The real daemon process's CPU and memory at 10 Hz, flying in the full-stack SITL (real time).

    python3 benchmarks/bench_daemon_sitl.py [--seconds 60] [--py-spy profile.txt]

Starts ``auv-sitl run --no-gcs`` (plant process + daemon, real drivers, DroneCAN over slcan or
vcan), arms the daemon over MAVLink (retrying until the arm is accepted) in ISMC holding 1 m,
then samples the daemon's /proc/PID/stat (utime + stime), its context switches and VmRSS, and
checks it is still armed at the end; then the armed cycles' compute_ms from the daemon's cycle
log. Prints the machine's load average so a figure taken on a busy machine is read as such.
``--py-spy FILE`` also records where the daemon spends its time (py-spy ``--format raw``,
collapsed stacks; py-spy counts a thread that waits for a core as busy, so on a loaded machine
its split is of wall time). ``--callbacks FILE`` writes the event loop's CPU per callback over
the window instead (thread CPU time, see ``benchmarks/loopcpu/sitecustomize.py``).
Target (issue 13): < 2 % of one core, RSS < 60 MB.
Not a test.
"""

from __future__ import annotations

import argparse
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MAVLINK20", "1")


def cpu_seconds(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / os.sysconf("SC_CLK_TCK")


def proc_status(pid: int, key: str) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1])
    return -1


def switches(pid: int) -> int:
    """Context switches of all the daemon's threads (each is a wakeup)."""
    total = 0
    for task in Path(f"/proc/{pid}/task").iterdir():
        for line in (task / "status").read_text().splitlines():
            if line.startswith(("voluntary_ctxt_switches:", "nonvoluntary_ctxt_switches:")):
                total += int(line.split()[1])
    return total


def thread_cpu(pid: int) -> dict[int, tuple[float, float]]:
    """(user, system) CPU seconds of each of the daemon's threads, by thread id."""
    out = {}
    tck = os.sysconf("SC_CLK_TCK")
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            f = (task / "stat").read_text().rsplit(")", 1)[1].split()
        except OSError:  # the thread ended
            continue
        out[int(task.name)] = (int(f[11]) / tck, int(f[12]) / tck)
    return out


def thread_summary(pid: int, before: dict, after: dict, wall: float) -> str:
    """The event-loop thread's share (user + system) and the other threads' together."""

    def pct(tids, i):
        return 100 * sum(after[t][i] - before.get(t, (0.0, 0.0))[i] for t in tids) / wall

    others = [t for t in after if t != pid]
    return (
        f"event-loop thread {pct([pid], 0):.2f} % user + {pct([pid], 1):.2f} % system; "
        f"{len(others)} other threads {pct(others, 0):.2f} % user + {pct(others, 1):.2f} % system"
    )


def cycle_log_summary(log_dir: Path) -> str:
    """compute_ms of the armed cycles from the daemon's cycle log (wall clock: on a shared machine
    it includes time the thread waited for a core; its CPU cost is what bench_loop measures)."""
    import csv

    import numpy as np

    ms = []
    for f in sorted(log_dir.glob("cycles-*.csv")):
        with f.open() as fh:
            ms += [float(r["compute_ms"]) for r in csv.DictReader(fh) if r["armed"] == "1"]
    if not ms:
        return "cycle log: no armed cycles"
    p10, p50, p99 = np.percentile(ms, [10, 50, 99])
    return f"cycle log: {len(ms)} armed cycles, compute_ms p10 {p10:.2f}, p50 {p50:.2f}, p99 {p99:.2f} (wall clock)"


def callback_env(path: str | None) -> dict[str, str]:
    """The environment that makes the daemon account its event loop's CPU per callback."""
    if not path:
        return {}
    here = str(Path(__file__).resolve().parent / "loopcpu")
    return {
        "AUV_BENCH_LOOP_CPU": str(Path(path).resolve()),
        "PYTHONPATH": os.pathsep.join(p for p in (here, os.environ.get("PYTHONPATH", "")) if p),
    }


class _WallClock:
    speedup = 1.0

    @staticmethod
    def now() -> float:
        return time.monotonic()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--py-spy", metavar="FILE", help="also record a py-spy profile of the daemon into FILE")
    ap.add_argument("--py-spy-rate", type=int, default=200, help="py-spy samples per second (default 200)")
    ap.add_argument("--callbacks", metavar="FILE", help="also write the event loop's CPU per callback into FILE")
    a = ap.parse_args()
    from pymavlink import mavutil

    from sitl.gcs import ScriptedGcs

    port = "14568"
    out = Path(tempfile.mkdtemp(prefix="bench-daemon-"))
    print(f"load average before: {os.getloadavg()[0]:.2f} (1 min) on {os.cpu_count()} cores")
    sitl = subprocess.Popen(
        [sys.executable, "-m", "sitl", "run", "--scenario", "tank-step", "--no-gcs", "--out", str(out)],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, AUV_SITL_MAVLINK_PORT=port, **callback_env(a.callbacks)),
    )
    spy = None
    try:
        assert sitl.stdout is not None
        for line in sitl.stdout:
            print("  sitl:", line.rstrip())
            if "daemon running" in line:
                break
        pid = int(
            subprocess.run(["pgrep", "-f", f"autopilot --config {out}"], capture_output=True, text=True).stdout.split()[
                0
            ]
        )
        gcs = ScriptedGcs(f"udpin:127.0.0.1:{port}", _WallClock(), log=lambda s: None)
        if not gcs.wait_heartbeat(30):
            raise SystemExit("no heartbeat from the daemon")
        gcs.pump(8.0)  # past the plant's t = 0
        print(f"arm: {'accepted' if gcs.arm(60.0) else 'REFUSED'}")
        gcs.setpoint(0.0, 0.0, 1.0, 0.0)
        gcs.pump(2.0)
        if a.py_spy and shutil.which("py-spy"):
            spy = subprocess.Popen(
                [
                    "py-spy",
                    "record",
                    "--pid",
                    str(pid),
                    "--format",
                    "raw",
                    "--rate",
                    str(a.py_spy_rate),
                    "--nonblocking",
                    "-o",
                    a.py_spy,
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        if a.callbacks:
            os.kill(pid, signal.SIGUSR1)  # the callbacks' window starts with ours
        c0, s0, w0, t0 = cpu_seconds(pid), switches(pid), time.monotonic(), thread_cpu(pid)
        rss = []
        end = w0 + a.seconds
        while time.monotonic() < end:
            rss.append(proc_status(pid, "VmRSS") / 1024)
            gcs.pump(1.0)
        wall = time.monotonic() - w0
        if a.callbacks:
            os.kill(pid, signal.SIGUSR2)
        cpu = (cpu_seconds(pid) - c0) / wall
        threads = thread_summary(pid, t0, thread_cpu(pid), wall)
        wakeups = (switches(pid) - s0) / wall
        hb = gcs.heartbeat
        armed = hb is not None and bool(hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        print(
            f"daemon CPU {100 * cpu:.2f} % of one core over {a.seconds:.0f} s at 10 Hz (target < 2 %), "
            f"{wakeups:.0f} context switches/s; RSS max {max(rss):.1f} MB (target < 60 MB); "
            f"{'still armed' if armed else 'NOT ARMED at the end'}; "
            f"load average after: {os.getloadavg()[0]:.2f}"
        )
        gcs.close()
        print(threads)
        print(cycle_log_summary(out / "log"))
    finally:
        if spy is not None:
            spy.send_signal(signal.SIGINT)
            spy.wait(30)
        sitl.send_signal(signal.SIGINT)
        sitl.wait(30)


if __name__ == "__main__":
    main()
