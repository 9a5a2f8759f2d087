"""The daemon's event-loop CPU per callback, for ``bench_daemon_sitl.py --callbacks``. Not a test.

Imported by Python at start-up (``sitecustomize``) when this directory is on PYTHONPATH; it does
nothing unless ``AUV_BENCH_LOOP_CPU`` names a file and the process is the daemon
(``python -m autopilot``). Then every asyncio callback (``Handle._run``) is timed with the
thread's CPU clock (user + system, so a send's kernel time counts) and accounted to its task's
coroutine or its function. SIGUSR1 starts the window (counters to zero), SIGUSR2 writes the
table to the file: share of one core, calls per second and CPU per call, by callback.
The wrapper costs about a microsecond per callback (~0.02 % of a core at the daemon's ~150/s).
"""

from __future__ import annotations

import os

_OUT = os.environ.get("AUV_BENCH_LOOP_CPU", "")


def _is_daemon() -> bool:
    try:
        with open("/proc/self/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return False
    return b"-m" in argv[:3] and b"autopilot" in argv[:3]


def _install(path: str) -> None:
    import asyncio.events
    import signal
    import time
    from collections import defaultdict

    acc: defaultdict[str, list[float]] = defaultdict(lambda: [0.0, 0])
    run = asyncio.events.Handle._run
    clock = time.thread_time
    window = [time.monotonic()]

    def name_of(handle) -> str:
        cb = handle._callback
        owner = getattr(cb, "__self__", None)
        if owner is not None and hasattr(owner, "get_coro"):  # a task's step: name its coroutine
            coro = owner.get_coro()
            return "task " + getattr(coro, "__qualname__", type(coro).__name__)
        return getattr(cb, "__qualname__", type(cb).__name__)

    def timed_run(self) -> None:
        c0 = clock()
        try:
            run(self)
        finally:
            a = acc[name_of(self)]
            a[0] += clock() - c0
            a[1] += 1

    def start(*_) -> None:
        acc.clear()
        window[0] = time.monotonic()

    def dump(*_) -> None:
        wall = time.monotonic() - window[0]
        rows = sorted(acc.items(), key=lambda kv: -kv[1][0])
        total = sum(c for c, _ in acc.values())
        lines = [f"event-loop callbacks over {wall:.1f} s: {100 * total / wall:.2f} % of one core"]
        lines += [
            f"{100 * c / wall:6.2f} %  {n / wall:7.1f}/s  {1e6 * c / max(n, 1):8.1f} us/call  {name}"
            for name, (c, n) in rows
        ]
        with open(path, "w") as f:
            f.write("\n".join(lines) + "\n")

    asyncio.events.Handle._run = timed_run  # type: ignore[method-assign]
    signal.signal(signal.SIGUSR1, start)
    signal.signal(signal.SIGUSR2, dump)


if _OUT and _is_daemon():
    _install(_OUT)
