"""A probe of the machine's own stalls, and which of the daemon's overruns they explain.

``python -m sitl.stallprobe`` sleeps :data:`TICK_S` at a time, at SCHED_FIFO priority
:data:`PROBE_PRIORITY` when it may (root or CAP_SYS_NICE; else normal, and it says so), and prints
one line per wake-up later than :data:`MIN_GAP_S`: ``GAP <monotonic end> <length>`` (s). A process
that does nothing but sleep and still wakes that late was not run at all: the machine stalled (a
virtual machine's host took its CPUs, the kernel did something non-preemptible), which no code of
ours caused nor can make up. The soak runs it beside the stack (:mod:`sitl.soak`) and splits the
daemon's overruns into those that fall in such a stall and its own.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Iterable, Sequence

TICK_S = 0.001
MIN_GAP_S = 0.004
PROBE_PRIORITY = 90
"""Above the daemon's (config/cyclops.yaml: 20): the probe must not wait for it."""
MATCH_BEFORE_S = 0.05
MATCH_AFTER_S = 0.15
"""An overrun at real time m falls in a stall (end e, length g) when e − g − MATCH_BEFORE_S ≤ m ≤
e + MATCH_AFTER_S: the cycle that found itself late runs just after the stall ends, and the log
stamps it at most a period or two (at 10x, 10 ms each) and its catch-up later."""


def attribute(overruns: Iterable[float], gaps: Sequence[tuple[float, float]]) -> tuple[list[float], list[float]]:
    """Split overrun times (s, real, monotonic) into (in a machine stall, the daemon's own), by the
    stalls ``gaps`` as (end, length) pairs (s, real, monotonic)."""
    machine: list[float] = []
    own: list[float] = []
    for m in overruns:
        hit = any(e - g - MATCH_BEFORE_S <= m <= e + MATCH_AFTER_S for e, g in gaps)
        (machine if hit else own).append(m)
    return machine, own


def parse(line: str) -> tuple[float, float] | None:
    """``GAP end length`` → (end, length); None for any other line."""
    parts = line.split()
    if len(parts) != 3 or parts[0] != "GAP":
        return None
    try:
        return float(parts[1]), float(parts[2])
    except ValueError:
        return None


def _schedule(priority: int) -> str:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f"normal ({exc.__class__.__name__}: {exc})"
    return f"SCHED_FIFO {priority}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sitl.stallprobe", description=__doc__.split("\n\n")[0])
    ap.add_argument("--min-gap", type=float, default=MIN_GAP_S, help="s (default: %(default)s)")
    ap.add_argument("--priority", type=int, default=PROBE_PRIORITY, help="SCHED_FIFO, 0: normal")
    args = ap.parse_args(argv)
    how = _schedule(args.priority) if args.priority > 0 else "normal"
    print(f"PROBE {how}", flush=True)
    last = time.monotonic()
    try:
        while True:
            time.sleep(TICK_S)
            now = time.monotonic()
            if now - last - TICK_S > args.min_gap:
                print(f"GAP {now:.4f} {now - last:.4f}", flush=True)
            last = now
    except (KeyboardInterrupt, BrokenPipeError):
        return 0


if __name__ == "__main__":
    sys.exit(main())
