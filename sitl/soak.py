"""``auv-sitl soak``: the full stack held at a depth for hours of simulated time, with the
daemon's resource use and log growth sampled at fixed simulated intervals.

Per interval (default one simulated hour): resident memory (RSS, MB) and open file descriptors
of the daemon and of the plant, control-loop overruns, failsafes raised (all are spurious: the
soak has no faults), the plant's worst lag behind the clock (ms, real) and the disk used by the
daemon's cycle CSVs, its tlog(s) and its state directory. Printed as a table and written as JSON
(``soak.json`` in the run directory).

Beside the stack runs a probe of the machine's own stalls (:mod:`sitl.stallprobe`): a process
that only sleeps, at a real-time priority above the daemon's, and notes every wake-up more than
4 ms late. The report splits the overruns into those that fall in such a stall (the machine did
not run anything: no code of ours can make that up) and the daemon's own; it counts both.

Bounded: at most :data:`MAX_HOURS` simulated hours; stoppable: Ctrl-C or SIGTERM ends the soak
early and the report covers what was flown. A plant or daemon that exits ends it too (reported),
and so does a speedup the machine does not hold once the vehicle is armed (the plant's lag, see
:class:`sitl.fullstack.Watch`): a soak's counts would then show the machine, not the daemon. With
``tolerate_lag`` the lag is only recorded per row.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from autopilot.config import load_vehicle
from autopilot.control.modes import Mode
from sitl.fullstack import (
    VEHICLE,
    ChildExited,
    Proc,
    SpeedupNotHeld,
    Terminated,
    Watch,
    install_signal_handlers,
    launch,
)
from sitl.scenario import load_scenario
from sitl.stallprobe import attribute, parse

MAX_HOURS = 24.0
FAILSAFE_RE = re.compile(r"failsafe (\w+): .* -> (\w+)")


@dataclass
class Sample:
    """One row of the soak report (times simulated, sizes in MB unless named otherwise): overruns
    and failsafes are counted from arming on, the lag is the worst in the row's interval."""

    t_h: float
    rss_daemon_mb: float
    rss_plant_mb: float
    fds_daemon: int
    fds_plant: int
    overruns: int
    failsafes: int
    lag_max_ms: float
    csv_mb: float
    tlog_mb: float
    state_kb: float
    stalls: int = 0  # machine stalls the probe saw in the interval
    stall_max_ms: float = 0.0  # the longest of them, ms (real)


def rss_mb(pid: int) -> float:
    """Resident set size of ``pid`` (MB), from /proc; nan when it is gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


def open_fds(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return -1


def du_mb(paths) -> float:
    total = 0
    for p in paths:
        try:
            total += p.stat().st_size
        except OSError:
            pass
    return total / 1e6


def last_overruns(log_dir: Path) -> int:
    """The cumulative ``overruns`` column of the newest cycle-log row (0 if none yet)."""
    files = sorted(log_dir.glob("cycles-*.csv"), key=lambda p: p.stat().st_mtime)
    if not files:
        return 0
    with open(files[-1], "rb") as f:
        header = f.readline().decode().strip().split(",")
        f.seek(0, os.SEEK_END)
        f.seek(max(0, f.tell() - 8192))
        lines = f.read().decode(errors="replace").splitlines()
    col = header.index("overruns") if "overruns" in header else None
    for ln in reversed(lines[1:]):
        row = ln.split(",")
        if col is not None and len(row) == len(header):
            try:
                return int(float(row[col]))
            except ValueError:
                continue
    return 0


def overrun_times(log_dir: Path, after: int) -> list[float]:
    """The simulated times (s) of the cycles that counted an overrun once the cumulative count
    passed ``after`` (the count at arming), one entry per overrun, over every cycle log."""
    out: list[float] = []
    prev = after
    for path in sorted(log_dir.glob("cycles-*.csv")):
        with open(path, encoding="utf-8", errors="replace") as f:
            header = f.readline().strip().split(",")
            if "overruns" not in header or "t" not in header:
                continue
            it, io, n = header.index("t"), header.index("overruns"), len(header)
            for ln in f:
                row = ln.split(",")
                if len(row) != n:
                    continue  # a row cut by the writer
                try:
                    count, t = int(float(row[io])), float(row[it])
                except ValueError:
                    continue
                if count > prev:
                    out.extend([t] * (count - prev))
                prev = max(prev, count)
    return out


class StallProbe:
    """:mod:`sitl.stallprobe` as a child of the soak (a :class:`sitl.fullstack.Proc`: its own
    session, ended with the soak even by SIGKILL, its output in ``stallprobe.log``); its stalls as
    (end, length) pairs, s (real, monotonic)."""

    def __init__(self, run_dir: Path) -> None:
        self.proc = Proc(
            "stallprobe", [sys.executable, "-m", "sitl.stallprobe"], dict(os.environ), run_dir / "stallprobe.log"
        )

    @property
    def how(self) -> str:
        """How the probe was scheduled, as it said."""
        return next((ln[6:].strip() for ln in list(self.proc.lines) if ln.startswith("PROBE ")), "not started")

    def between(self, m0: float, m1: float) -> list[tuple[float, float]]:
        gaps = (parse(ln) for ln in list(self.proc.lines))
        return [g for g in gaps if g is not None and m0 < g[0] <= m1]

    def stop(self) -> None:
        self.proc.stop()


def failsafes_after_arm(daemon: Proc) -> int:
    """Failsafes raised (``failsafe NAME: reason -> action`` in the daemon's log) since it armed."""
    lines = list(daemon.lines)
    start = next((i for i, ln in enumerate(lines) if "armed by" in ln), len(lines))
    return sum(1 for ln in lines[start:] if FAILSAFE_RE.search(ln))


def sample(
    t_sim: float,
    t_prev: float,
    plant: Proc,
    daemon: Proc,
    run_dir: Path,
    watch: Watch,
    overruns0: int = 0,
    stalls: Sequence[tuple[float, float]] = (),
) -> Sample:
    """The row for the interval (t_prev, t_sim] (s, simulated); ``overruns0``: the count at arming;
    ``stalls``: the machine's stalls in it, (end, length) s real."""
    lag = [r["lag_real_s"] for r in watch.lag_reports if t_prev < r["t"] <= t_sim]
    return Sample(
        t_h=round(t_sim / 3600.0, 3),
        rss_daemon_mb=round(rss_mb(daemon.p.pid), 2),
        rss_plant_mb=round(rss_mb(plant.p.pid), 2),
        fds_daemon=open_fds(daemon.p.pid),
        fds_plant=open_fds(plant.p.pid),
        overruns=last_overruns(run_dir / "log") - overruns0,
        failsafes=failsafes_after_arm(daemon),
        lag_max_ms=round(1000 * max(lag, default=0.0), 1),
        csv_mb=round(du_mb((run_dir / "log").glob("cycles-*.csv")), 3),
        tlog_mb=round(du_mb(run_dir.glob("*.tlog*")) + du_mb((run_dir / "log").glob("*.tlog*")), 3),
        state_kb=round(1000 * du_mb((run_dir / "state").rglob("*")), 1),
        stalls=len(stalls),
        stall_max_ms=round(1000 * max((g for _, g in stalls), default=0.0), 1),
    )


def growth_per_hour(rows: list[Sample], field: str) -> float | None:
    """Least-squares slope of ``field`` per simulated hour over the rows after the first (the
    first interval includes start-up allocation)."""
    pts = [(r.t_h, getattr(r, field)) for r in rows[1:]]
    if len(pts) < 2:
        return None
    n = len(pts)
    mx = sum(p[0] for p in pts) / n
    my = sum(p[1] for p in pts) / n
    sxx = sum((p[0] - mx) ** 2 for p in pts)
    return None if sxx == 0 else sum((p[0] - mx) * (p[1] - my) for p in pts) / sxx


def format_table(rows: list[Sample]) -> str:
    head = (
        f"{'t (h)':>6} {'RSS d (MB)':>10} {'RSS p (MB)':>10} {'fds d':>5} {'fds p':>5} {'overruns':>8} "
        f"{'failsafes':>9} {'lag (ms)':>8} {'CSV (MB)':>8} {'tlog (MB)':>9} {'state (kB)':>10} "
        f"{'stalls':>6} {'stall (ms)':>10}"
    )
    out = [head]
    for r in rows:
        out.append(
            f"{r.t_h:6.2f} {r.rss_daemon_mb:10.2f} {r.rss_plant_mb:10.2f} {r.fds_daemon:5d} {r.fds_plant:5d} "
            f"{r.overruns:8d} {r.failsafes:9d} {r.lag_max_ms:8.1f} {r.csv_mb:8.2f} {r.tlog_mb:9.2f} "
            f"{r.state_kb:10.1f} {r.stalls:6d} {r.stall_max_ms:10.1f}"
        )
    return "\n".join(out)


def soak(
    scenario: str,
    hours: float,
    speedup: float,
    every: float,
    run_dir: Path,
    log,
    tolerate_lag: bool = False,
    realtime_priority: int = 0,
) -> dict:
    """Hold ``scenario``'s step depth (its plant, its gains) in ISMC for ``hours`` simulated hours;
    returns the report (also written to ``run_dir/soak.json``). ``realtime_priority``: the
    daemon's SCHED_FIFO priority, as on the vehicle (0: normal scheduling, the SITL file's)."""
    if not 0 < hours <= MAX_HOURS:
        raise ValueError(f"--hours must be in (0, {MAX_HOURS:g}], got {hours}")
    if not every > 0:
        raise ValueError(f"--every must be > 0 s, got {every}")
    scn = load_scenario(scenario)
    vehicle = load_vehicle(VEHICLE)
    run_dir.mkdir(parents=True, exist_ok=True)
    duration = hours * 3600.0
    rows: list[Sample] = []
    stopped = "completed"
    overruns0 = 0
    probe = StallProbe(run_dir)
    try:
        plant, daemon, clock, gcs_port, _ = launch(
            scn, scenario, speedup, run_dir, log, realtime_priority=realtime_priority
        )
    except BaseException:
        probe.stop()
        raise

    def real(t_sim: float) -> float:  # the shared clock's simulated time → monotonic, s
        return clock.epoch + t_sim / clock.speedup

    def row(t_sim: float, t_prev: float) -> Sample:
        stalls = probe.between(real(t_prev), real(t_sim))
        return sample(t_sim, t_prev, plant, daemon, run_dir, watch, overruns0, stalls)

    watch = Watch(plant, daemon, speedup, log, tolerate_lag=tolerate_lag)
    watch.since = float("inf")  # a lag counts once armed (recorded per row in any case)
    gcs = None
    t_start = time.monotonic()
    try:
        from sitl.fullstack import push_gains
        from sitl.gcs import ScriptedGcs

        gcs = ScriptedGcs(f"udpout:127.0.0.1:{gcs_port}", clock, lambda m: None, abort_check=watch.check)
        if not gcs.wait_heartbeat(30.0):
            raise ChildExited("no HEARTBEAT from the daemon within 30 s")
        push_gains(gcs, vehicle, scn, log)
        gcs.wait_until(0.0)
        mode = Mode.ISMC
        gcs.set_mode(mode)
        if not gcs.arm(60.0):
            raise ChildExited("the daemon refused to arm: " + "; ".join(gcs.texts[-3:]))
        ref = scn.reference
        z = ref.value[2] if ref.kind == "step" else ref.start[2]
        gcs.setpoint(0.0, 0.0, z, 0.0)
        overruns0 = last_overruns(run_dir / "log")
        watch.since = clock.now()  # from now on a lag would be flown into the counts
        log(
            f"soak: armed in {mode.name}, holding z = {z:g} m for {hours:g} simulated h at speedup {speedup:g} "
            f"(a row every {every:g} s simulated); Ctrl-C to stop early"
        )
        next_row = every
        while clock.now() < duration:
            gcs.pump(0.2)
            del gcs.texts[:-50]  # bounded: only the newest texts are kept
            if clock.now() >= next_row:
                rows.append(row(clock.now(), next_row - every))
                log(format_table(rows[-1:]).splitlines()[-1])
                next_row += every
        gcs.disarm()
    except (ChildExited, SpeedupNotHeld) as exc:
        stopped = f"stopped: {exc}"
        log(f"soak {stopped}" + ("; try a lower --speedup" if isinstance(exc, SpeedupNotHeld) else ""))
    except (KeyboardInterrupt, Terminated):
        stopped = "stopped by the operator"
        log("soak stopped by the operator; reporting what was flown")
    finally:
        if stopped != "completed" and plant.p.poll() is None and daemon.p.poll() is None and clock.now() > 0:
            rows.append(row(clock.now(), 3600.0 * rows[-1].t_h if rows else 0.0))
        if gcs is not None:
            gcs.close()
        for p in (daemon, plant):
            p.stop()
        probe.stop()
    armed_from = real(watch.since) if watch.since != float("inf") else float("inf")
    stalls = probe.between(armed_from, real(3600.0 * rows[-1].t_h) if rows else armed_from)
    in_stall, own = attribute([real(t) for t in overrun_times(run_dir / "log", overruns0)], stalls)
    report = {
        "scenario": scn.name,
        "hours_requested": hours,
        "speedup": speedup,
        "every_s": every,
        "result": stopped,
        "wall_s": round(time.monotonic() - t_start, 1),
        "run_dir": str(run_dir),
        "speedup_held": not watch.not_held(),
        "rss_daemon_growth_mb_per_h": growth_per_hour(rows, "rss_daemon_mb"),
        "rss_plant_growth_mb_per_h": growth_per_hour(rows, "rss_plant_mb"),
        "csv_growth_mb_per_h": growth_per_hour(rows, "csv_mb"),
        "tlog_growth_mb_per_h": growth_per_hour(rows, "tlog_mb"),
        "failsafes": rows[-1].failsafes if rows else 0,
        "overruns": rows[-1].overruns if rows else 0,
        "overruns_in_machine_stalls": len(in_stall),
        "overruns_own": len(own),
        "overruns_own_at_s": [round((m - clock.epoch) * clock.speedup, 2) for m in own][:100],
        "machine_stalls": len(stalls),
        "machine_stall_max_ms": round(1000 * max((g for _, g in stalls), default=0.0), 1),
        "stall_probe": probe.how,
        "scheduling": daemon_scheduling(run_dir / "daemon.log"),
        "rows": [asdict(r) for r in rows],
    }
    (run_dir / "soak.json").write_text(json.dumps(report, indent=2))
    return report


def daemon_scheduling(log_path: Path) -> str:
    """How the daemon was scheduled, as its log says (SCHED_FIFO or why not; normal otherwise)."""
    try:
        text = log_path.read_text(errors="replace")
    except OSError:
        return "unknown (no daemon log)"
    for line in text.splitlines():
        if "real-time scheduling:" in line:
            return line.split("real-time scheduling:", 1)[1].strip()
        if "cannot set SCHED_FIFO" in line:
            return "normal: " + line.split("cannot set ", 1)[1].strip()
    return "normal (daemon.realtime.priority 0)"


def main(args) -> int:
    run_dir = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix="auv-sitl-soak-"))
    install_signal_handlers()

    def log(msg):
        print(msg, flush=True)

    rep = soak(
        args.scenario,
        float(args.hours),
        float(args.speedup),
        float(args.every),
        run_dir,
        log,
        tolerate_lag=args.tolerate_lag,
        realtime_priority=args.realtime,
    )
    print(format_table([Sample(**r) for r in rep["rows"]]))
    g = rep["rss_daemon_growth_mb_per_h"]
    print(
        f"{rep['result']}; failsafes {rep['failsafes']}, overruns {rep['overruns']} "
        f"({rep['overruns_in_machine_stalls']} in {rep['machine_stalls']} stalls of the machine, "
        f"{rep['overruns_own']} its own), daemon RSS growth "
        + (f"{g:+.2f} MB/h" if g is not None else "n/a (fewer than 3 rows)")
        + f", speedup {'held' if rep['speedup_held'] else 'NOT HELD'}, daemon scheduling {rep['scheduling']}; "
        + f"wrote {run_dir / 'soak.json'}"
    )
    ok = rep["result"] == "completed" and rep["failsafes"] == 0
    return 0 if ok else 1
