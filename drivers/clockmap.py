"""A device's own clock mapped to the receiving clock, for a sensor whose reports carry their
time of validity (Water Linked DVLs: ``time_of_validity`` and ``time_of_transmission``, µs).

A report's transmission time on the device's clock, ``t_tx``, and its receipt on ours, ``t_rx``,
differ by the clocks' offset plus the transport and reading delay, which is never negative:

    t_rx − t_tx = offset + delay_k,   delay_k ≥ delay_min

so the smallest ``t_rx − t_tx`` of the recent reports is the offset (to the shortest delay seen),
and a report's time of validity on our clock is ``t_tv + min(t_rx − t_tx)``: the one-way
minimum filter of clock translation. Its latency, receipt minus validity, is then

    latency = (t_tx − t_tv) + (t_rx − t_tx) − min(t_rx − t_tx)

the device's own latency plus how much later than the promptest report this one was read. A
report the daemon read late (a busy event loop, a slow link) therefore carries its true age to
the estimator instead of passing for fresh. The minimum is taken over a window of ``window_s``
of our clock, so a drifting device clock costs at most its drift over the window (50 ppm over
20 s: 1 ms). A report more than :data:`MAX_LATENCY_S` later than the minimum says the device's
clock stepped (a reboot, a time sync): the window restarts from it.
"""

from __future__ import annotations

import math
from collections import deque

from drivers.samples import transmission_latency

MAX_LATENCY_S = 2.0  # s: a longer apparent age is a step of the device's clock, not a latency


class DeviceClock:
    def __init__(self, window_s: float = 20.0):
        self.window_s = float(window_s)
        self._mins: deque[tuple[float, float]] = deque()  # (t_rx, offset), offsets ascending
        self.steps = 0  # times the device's clock was seen to step (the window restarted)

    def latency(self, own_latency: float, t_tx: float, t_rx: float) -> float:
        """s from the report's time of validity to its receipt ``t_rx`` (our clock, s), given the
        device's ``own_latency`` (transmission − validity, s) and its transmission time ``t_tx``
        (the device's clock, s). nan in, nan out."""
        off = t_rx - t_tx
        if not (math.isfinite(own_latency) and math.isfinite(off)):
            return math.nan
        mins = self._mins
        while mins and mins[-1][1] >= off:
            mins.pop()
        mins.append((t_rx, off))
        while mins[0][0] < t_rx - self.window_s:
            mins.popleft()
        late = off - mins[0][1]
        if late > MAX_LATENCY_S:  # the device's clock stepped
            self.steps += 1
            mins.clear()
            mins.append((t_rx, off))
            late = 0.0
        return own_latency + late

    def of_report(self, time_of_validity: object, time_of_transmission: object, t_rx: float) -> float:
        """:meth:`latency` of a Water Linked report's two µs fields (validated as
        :func:`~drivers.samples.transmission_latency` does; nan when they are not usable)."""
        own = transmission_latency(time_of_validity, time_of_transmission)
        if not math.isfinite(own):
            return own
        return self.latency(own, float(time_of_transmission) * 1e-6, t_rx)  # type: ignore[arg-type]
