"""Clocks for the control loop: the real monotonic clock, or a scaled one for the SITL.

A scaled clock runs ``speedup`` times faster than real time from a shared ``epoch`` (seconds of
CLOCK_MONOTONIC, which every process on the machine shares), so the plant process and the daemon
agree on simulated time without talking: t_sim = speedup · (monotonic() − epoch).
"""

from __future__ import annotations

import asyncio
import time

SPIN = 0.0015  # s: the event loop's timers wake up to ~1 ms late (epoll has ms resolution)


class Clock:
    """Real time: ``now()`` is time.monotonic(), ``sleep_until`` sleeps on the event loop."""

    speedup = 1.0

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t: float) -> None:
        dt = t - self.now()
        if dt > 0:
            await asyncio.sleep(dt / self.speedup)

    async def sleep_until_precise(self, t: float) -> None:
        """For the control loop's deadlines only: sleep on the event loop until SPIN before
        ``t``, then the rest with a blocking sleep (at most SPIN once per cycle): a deadline
        is met to ~0.1 ms instead of the ~1 ms an asyncio timer alone gives. Not for loops
        that wait often (a blocking sleep each time would starve the other tasks)."""
        dt = (t - self.now()) / self.speedup
        if dt > SPIN:
            await asyncio.sleep(dt - SPIN)
        rest = (t - self.now()) / self.speedup
        if 0 < rest <= SPIN:
            time.sleep(rest)

    def __call__(self) -> float:
        return self.now()


class ScaledClock(Clock):
    """Simulated time running ``speedup``× real time from ``epoch`` (monotonic seconds)."""

    def __init__(self, speedup: float, epoch: float | None = None):
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.speedup = float(speedup)
        self.epoch = time.monotonic() if epoch is None else float(epoch)

    def now(self) -> float:
        return self.speedup * (time.monotonic() - self.epoch)


class ManualClock(Clock):
    """A clock that only moves when told (tests): ``sleep_until`` jumps to the deadline."""

    def __init__(self, t: float = 0.0):
        self.t = float(t)

    def now(self) -> float:
        return self.t

    async def sleep_until(self, t: float) -> None:
        if t > self.t:
            self.t = t
        await asyncio.sleep(0)

    sleep_until_precise = sleep_until
