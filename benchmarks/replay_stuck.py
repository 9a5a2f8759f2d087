"""Stuck-thruster detection time and false failures of the real health monitor, on replayed flights.

    PYTHONPATH=$PWD python3 benchmarks/replay_stuck.py --stuck RUN_DIR --calm RUN_DIR [--instants 48]
        [--speedup 10] [--seed 1] [--set FAST_FROZEN_SPAN_S=0.1 ...]

``RUN_DIR`` is the ``--out`` of a full-stack flight (``python3 -m sitl.cli run --scenario S
--speedup 10 --out RUN_DIR``); its ``log/cycles-*.csv`` gives the per-cycle commanded thrusts
(``thrust1..8`` minus ``probe1..8``) and the cycle instants ``t`` of that flight (their real
scheduling jitter). ``--stuck`` is a fault-thruster-stuck flight: only its part before the fault
(42.4 s) is used. ``--calm`` is a tank-step flight (a calm sea: commands that barely move).

The commands are replayed open loop through an ESC bus modelled on :mod:`sitl.esc_emulator`
(a plant step of 10 ms: commands reach the ESC ``cmd_lat`` after they are sent, the rotor
follows the command it obeys through a first-order spin-up of ``tau`` and its rpm is published
at ``status_hz`` from a common phase, a status reaches the daemon ``st_lat`` after it is sent) and
the daemon's cycle (at each logged instant: poll the statuses arrived, stamp them with the poll
time, :meth:`drivers.thrusters.health.HealthMonitor.update` with the commands of the last cycle
and the daemon's ESC floor, then send this cycle's commands). The monitor is the real one, with
the driver's default health options (``ThrusterOptions``) and the daemon's floor: at speedup 10
``min_timeout = ESC_FLOOR_REAL · 10 = 1 s``, at speedup 1 none (the vehicle).

Printed per setting:

- **stuck**: ``--instants`` fault instants spread over each flight's armed part, thruster
  ``k mod 8`` for instant ``k`` (surge 1-2, vectored 3-6, heave 7-8): its ESC keeps its command
  from then on and keeps reporting. Median / p90 / max detection time (s), how many above
  0.5 s, how many not detected within 3 s (a command that does not move cannot show a stuck
  rotor), and any other thruster failed meanwhile (a false failure).
- **healthy**: each whole flight with no fault, nominal and under hostile timing: random status
  transport jitter (``jitter``, s), late daemon cycles (``late``: each poll up to that much late),
  and plant stalls of 0.6 s simulated every 10 s (no plant step, so no status and no command
  obeyed, then the missed time integrated in one step under the latest command, as the SITL's
  plant does); and the soak's aliasing case (``aliasing``: each status one report period late
  with probability 0.3, and the vectored four's commands replaced by dead-band chatter, -332 rpm
  with one-cycle blips to +461 rpm). Any failed thruster is a false failure.

``--set NAME=VALUE`` overrides a constant of :mod:`drivers.thrusters.health` for the run (to
compare candidates). Not a test: it measures (speed of detection on many instants goes here, not
in tests/).
"""

from __future__ import annotations

import argparse
import csv
import glob
import math
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drivers.thrusters import health as health_mod
from drivers.thrusters.base import EscStatus, ThrusterOptions
from drivers.thrusters.curve import ThrustCurve
from drivers.thrusters.health import HealthMonitor

FAULT_T = 42.4  # s: fault-thruster-stuck's fault (config/scenarios/fault-thruster-stuck.yaml)
PLANT_H = 0.01  # s: the plant's step (sitl/plant_process.py: period / substeps <= 10 ms)
CURVE = ThrustCurve(max_forward_N=50.0, max_reverse_N=50.0)  # config/sitl.yaml's curves
OPTS = ThrusterOptions()
LIMITS = OPTS.health_limits()
TRACE = False  # --trace: print the statuses and commands before a false failure


@dataclass(frozen=True)
class Setting:
    """One timing setting of the replay (s, Hz; simulated time)."""

    name: str
    min_timeout: float  # the daemon's ESC floor
    status_hz: float = 10.0
    tau: float = 0.05  # spin-up time constant
    cmd_lat: float = 0.02  # command sent -> obeyed by the ESC
    st_lat: float = 0.02  # status sent -> readable by the daemon
    jitter: float = 0.0  # extra random delay of each burst of statuses (a late reader), uniform [0, jitter]
    spread: float = 0.0  # ... and of each status frame in it, uniform [0, spread]
    late: float = 0.0  # extra random lateness of each daemon cycle, uniform [0, late]
    stall_every: float = 0.0  # a plant stall of stall_s every this many s (0: none)
    stall_s: float = 0.6
    p_late: float = 0.0  # each status frame one report period later with this probability (aliasing)
    blips: bool = False  # the vectored four chatter across the dead band: -332 rpm, +461 for one cycle (30 %)
    stall_first: float = 7.0  # s after the replay's start (a stuck replay starts 8 s before its fault)


def load(run: Path) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Cycle instants (s), the normalised commands sent per cycle (n×8) and armed flags of a flight."""
    files = sorted(glob.glob(str(run / "log" / "cycles-*.csv")))
    if not files:
        raise SystemExit(f"{run}: no log/cycles-*.csv")
    with open(files[0], newline="") as f:
        rows = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    thrust = np.array([[float(r[f"thrust{i}"]) - float(r.get(f"probe{i}") or 0.0) for i in range(1, 9)] for r in rows])
    armed = np.array([r["armed"] == "1" for r in rows])
    u = np.asarray(CURVE.command(thrust), dtype=float)
    return t, u, armed


class Bus:
    """Eight ESCs on one bus, stepped on the plant's grid (sitl.esc_emulator semantics)."""

    def __init__(self, s: Setting, rng: np.random.Generator, t0: float) -> None:
        self.s, self.rng = s, rng
        self.raw = np.zeros(8)  # the command each ESC obeys
        self.u = np.zeros(8)  # rotor speed / max_rpm, lagged
        self.pending: list[tuple[float, np.ndarray]] = []  # (arrival, command) on the bus
        self.out: list[tuple[float, int, int]] = []  # (readable at, ESC, rpm): statuses in flight
        self.arrive = [-math.inf] * 8  # the last arrival per ESC
        self.t_plant = self.t_step = t0
        self.next_status = t0
        self.stuck: int | None = None
        self.stalled_until = -math.inf
        self.next_stall = t0 + s.stall_first if s.stall_every > 0 else math.inf

    def send(self, t: float, cmd: np.ndarray) -> None:
        self.pending.append((t + self.s.cmd_lat, cmd.copy()))

    def advance(self, t: float) -> None:
        """Plant steps up to ``t``."""
        s = self.s
        while self.t_plant + PLANT_H <= t + 1e-12:
            p = self.t_plant = self.t_plant + PLANT_H
            if p >= self.next_stall:
                self.stalled_until, self.next_stall = p + s.stall_s, self.next_stall + s.stall_every
            if p < self.stalled_until:
                continue  # the plant stands: no command obeyed, no status sent
            dt, self.t_step = p - self.t_step, p  # a stall's missed time, integrated in one step
            while self.pending and self.pending[0][0] <= p:
                _, cmd = self.pending.pop(0)
                for e in range(8):
                    if e != self.stuck:
                        self.raw[e] = cmd[e]
            a = 1.0 if s.tau <= 0 else -math.expm1(-dt / s.tau)
            self.u += (self.raw - self.u) * a
            if p >= self.next_status - 1e-9:
                self.next_status = max(self.next_status + 1.0 / s.status_hz, p)
                rpm = np.round(OPTS.max_rpm * self.u)
                burst = s.st_lat + (self.rng.uniform(0.0, s.jitter) if s.jitter > 0 else 0.0)
                for e in range(8):  # one frame per ESC; a bus delivers each ESC's frames in order
                    lat = burst + (self.rng.uniform(0.0, s.spread) if s.spread > 0 else 0.0)
                    if s.p_late > 0 and self.rng.random() < s.p_late:
                        lat += 1.0 / s.status_hz  # emitted just before the command came: it shows the one before
                    self.arrive[e] = max(self.arrive[e], p + lat)
                    self.out.append((self.arrive[e], e, int(rpm[e])))

    def read(self, t: float) -> list[tuple[int, int, int]]:
        """(ESC, its newest rpm, how many of its statuses arrived) of the statuses readable at ``t``."""
        got: dict[int, tuple[int, int]] = {}
        for _, e, rpm in sorted(x for x in self.out if x[0] <= t):
            got[e] = (rpm, got.get(e, (0, 0))[1] + 1)
        self.out = [x for x in self.out if x[0] > t]
        return [(e, rpm, n) for e, (rpm, n) in got.items()]


def fly(
    t: np.ndarray,
    u: np.ndarray,
    s: Setting,
    rng: np.random.Generator,
    i0: int,
    i1: int,
    stuck: int | None = None,
    tf: float = math.inf,
) -> tuple[float | None, list[str]]:
    """Replay cycles i0..i1; return (detection time of ``stuck`` after ``tf`` or None, false failures)."""
    mon = HealthMonitor(8, LIMITS)
    bus = Bus(s, rng, t[i0] - 1.0)  # the bus runs before the replay: its statuses are there at once
    bus.advance(t[i0] - 0.1)
    seq = [0] * 8
    sts: list[EscStatus | None] = [None] * 8
    sent = np.zeros(8)
    false: list[str] = []
    trace: list = []
    now = -math.inf
    for i in range(i0, i1):
        # a late cycle: up to ``late`` after its logged instant, never before the previous one
        now = max(now + 1e-3, t[i] + (rng.uniform(0.0, s.late) if s.late > 0 else 0.0))
        if stuck is not None and now >= tf and bus.stuck is None:
            bus.advance(tf)
            bus.stuck = stuck
        bus.advance(now)
        for e, rpm, n in bus.read(now):
            seq[e] += n
            sts[e] = EscStatus(
                t=now, rpm=rpm, voltage=16.0, current=1.0, temperature_c=20.0, error_count=0, esc_index=e, seq=seq[e]
            )
        h = mon.update(now, sts, sent.tolist(), s.min_timeout)
        if TRACE:
            trace.append((now, [(x.t, x.seq, x.rpm) if x else None for x in sts], OPTS.max_rpm * sent))
        bad = [e for e in range(8) if not h[e].ok and e != stuck]
        if bad:
            false.extend(f"{e + 1}@{now:.1f}: {h[e].reason}" for e in bad)
            for now_, st_, c_ in trace[-15:]:
                x = st_[bad[0]]
                print(
                    f"    trace {bad[0] + 1}: now {now_:.3f} status {x} sent before {c_[bad[0]]:.0f}", file=sys.stderr
                )
            return None, false
        if stuck is not None and not h[stuck].ok:
            fly.reason = h[stuck].reason  # type: ignore[attr-defined]
            return now - tf, false
        if stuck is not None and now > tf + 3.0:
            return None, false
        sent = u[i]
        if s.blips:  # the soak's aliasing case (tests/thrusters/test_health.py, one-cycle command blips)
            sent = sent.copy()
            for e in (2, 3, 4, 5):
                sent[e] = (461.0 if rng.random() < 0.3 else -332.0) / OPTS.max_rpm
        bus.send(now, sent)
    return None, false


def armed_span(t: np.ndarray, armed: np.ndarray, end: float) -> tuple[float, float]:
    """First armed instant + 10 s (the monitor settled, the vehicle at depth) to ``end`` − 1 s."""
    return float(t[np.argmax(armed)]) + 10.0, min(end, float(t[armed][-1])) - 3.5


def settings(speedup: float) -> list[Setting]:
    if speedup > 1:
        floor = 0.1 * speedup
        base = Setting(f"{speedup:g}x", floor)
        return [
            base,
            Setting(f"{speedup:g}x jitter 0.1 s", floor, jitter=0.1, spread=0.02),
            Setting(f"{speedup:g}x late 0.1 s", floor, late=0.1),
            Setting(f"{speedup:g}x late 0.3 s + jitter", floor, late=0.3, jitter=0.1, spread=0.02),
            Setting(f"{speedup:g}x stall 0.6 s", floor, stall_every=10.0),
            Setting(f"{speedup:g}x aliasing", floor, p_late=0.3, blips=True),
        ]
    return [
        Setting("1x", 0.0, cmd_lat=0.002, st_lat=0.002),
        Setting("1x jitter 0.05 s", 0.0, cmd_lat=0.002, st_lat=0.002, jitter=0.05, spread=0.005),
        Setting("1x late 0.05 s", 0.0, cmd_lat=0.002, st_lat=0.002, late=0.05),
        Setting("1x aliasing", 0.0, cmd_lat=0.002, st_lat=0.002, p_late=0.3, blips=True),
    ]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--stuck", type=Path, required=True, help="a fault-thruster-stuck flight's --out")
    ap.add_argument("--calm", type=Path, required=True, help="a tank-step flight's --out")
    ap.add_argument("--instants", type=int, default=48)
    ap.add_argument("--speedup", type=float, nargs="+", default=[10.0, 1.0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--set", action="append", default=[], help="NAME=VALUE: a health constant")
    ap.add_argument("--verbose", action="store_true", help="every instant's detection time")
    ap.add_argument("--no-healthy", action="store_true", help="skip the whole-flight false-failure runs")
    ap.add_argument("--trace", action="store_true", help="the statuses and commands before each false failure")
    a = ap.parse_args(argv)
    global TRACE
    TRACE = a.trace
    for kv in a.set:
        k, v = kv.split("=")
        if not hasattr(health_mod, k):
            raise SystemExit(f"no constant {k} in drivers.thrusters.health")
        setattr(health_mod, k, type(getattr(health_mod, k))(float(v)))
    flights = {"stuck": (load(a.stuck), FAULT_T), "calm": (load(a.calm), math.inf)}
    print(f"health: {health_mod.__file__} {' '.join(a.set)}")
    print(
        "| setting | flight | stuck: n | median (s) | p90 (s) | max (s) | > 0.5 s | undetected | false (stuck runs) |"
        " false (healthy flight) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    for sp in a.speedup:
        for s in settings(sp):
            rng = np.random.default_rng(a.seed)
            for name, ((t, u, armed), end) in flights.items():
                lo, hi = armed_span(t, armed, end)
                n = a.instants // len(flights)
                det, undet, false_stuck = [], 0, 0
                for k, tf in enumerate(np.linspace(lo, hi, n)):
                    rotor = k % 8
                    i0 = int(np.searchsorted(t, tf - 8.0))
                    i1 = int(np.searchsorted(t, tf + 3.2))
                    d, false = fly(t, u, s, rng, i0, i1, rotor, float(tf))
                    if a.verbose:
                        print(
                            f"  {s.name} {name} tf={tf:.2f} rotor {rotor + 1}: {d} {false[:1]}",
                            getattr(fly, "reason", ""),
                            file=sys.stderr,
                        )
                    if false:
                        false_stuck += 1
                        print(f"  false {s.name} {name} tf={tf:.2f} rotor {rotor + 1}: {false[0]}", file=sys.stderr)
                    elif d is None:
                        undet += 1
                    else:
                        det.append(d)
                healthy = "-"
                if not a.no_healthy:
                    i0 = int(np.searchsorted(t, lo - 8.0))
                    i1 = int(np.searchsorted(t, min(end, float(t[-1]))))
                    _, false = fly(t, u, s, rng, i0, i1)
                    healthy = str(len(false))
                    for x in false:
                        print(f"  false {s.name} {name} healthy: {x}", file=sys.stderr)
                dd = np.array(det) if det else np.array([math.nan])
                print(
                    f"| {s.name} | {name} | {n} | {np.median(dd):.2f} | {np.percentile(dd, 90):.2f} | {dd.max():.2f} |"
                    f" {int((dd > 0.5).sum())} | {undet} | {false_stuck} | {healthy} |",
                    flush=True,
                )


if __name__ == "__main__":
    main()
