"""The measured delay and the sampled-loop check at it (issue 9, item 1).

Every cycle the daemon gives :meth:`DelayMonitor.update` how old each sensor's newest
measurement is at the instant the cycle's force acts (s: sensor timestamp → thrust applied,
the actuation delay included). The monitor keeps a window of them and, every
``CHECK_EVERY`` cycles, runs the sampled-loop check
(:func:`autopilot.control.sampled.validate_sampled`) at the worst sensor's 95th percentile.
With ``control.predictor`` the check is the predictor's loop (``predicted=True``). A gain set
that passes at the configured ``delay_samples`` but not at the measured delay is a pre-arm
failure (:meth:`error`) and, while armed, a warning: never flown silently.

The delay guard (``control.delay_guard: widen``). At each check the monitor also asks which
boundary layer Ω per axis the sliding-mode laws need at the measured delay
(:func:`autopilot.control.widen.widened_omegas`, at :func:`~autopilot.control.widen.guard_delay`,
cached by the delay rounded up to ``GUARD_RESOLUTION`` samples), on the last ``GUARD_WINDOW``
cycles' p95 (a late spike at arming costs seconds, not the 10 s window). With the predictor
the delay the guard judges is the least p95 over the sensors: the lateness of the daemon's reads, which
every sensor shares (the FOG's, its own latency 2 ms); the predictor covers each sensor's own
latency and rate (the DVL's p95 is 0.2-0.27 s in flights that met every bound). Without it,
the worst sensor's, as the check above. The guard acts only while armed: its windows start
afresh at arming (the start-up's stale sensors are not the flight's), and disarming returns
the configured gains. When the configured Ω fail
there, :meth:`flown` gives the gains with Ω widened (never narrowed while late) and the daemon
retunes the bank bumplessly; each change is one warning naming the axes, the old and new Ω
and the delay. When the configured gains pass with ``RESTORE_MARGIN`` samples of delay to
spare for ``RESTORE_S`` s, the configured gains return (bumplessly, one notice). When no Ω up
to ``control.omega_max`` passes on some axis, :attr:`beyond` is set: the daemon flies the
widest Ω and raises the ``delay_beyond`` failsafe with the configured action (default warn).
PD+NC has no boundary layer: the guard leaves it as it is; the pre-arm check and the warning
above still cover it.
"""

from __future__ import annotations

import math
from collections import deque

from autopilot.control.gains import AXES
from autopilot.control.sampled import validate_sampled
from autopilot.control.widen import LAWS, guard_delay, widened_omegas, with_omegas
from autopilot.daemon.prefetch import Prefetch
from autopilot.errors import ConfigError

WINDOW = 100  # cycles of delay kept per sensor (10 s at 10 Hz)
CHECK_EVERY = 10  # cycles between checks (eigenvalues: not every cycle)
RESOLUTION = 0.1  # samples: the measured delay is rounded up to this before the (cached) check
MAX_SAMPLES = 10.0  # the longest delay the check models (control.delay_samples' bound)
GUARD_RESOLUTION = 0.25  # samples: the guard's delay is rounded up to this (≤ 41 cached Ω searches)
RESTORE_MARGIN = 0.5  # samples of delay the configured gains must have to spare before they return
RESTORE_S = 3.0  # s (the vehicle's clock) of passing with that margin before they return
GUARD_WINDOW = 30  # cycles (3 s) the guard's p95 looks back: a late spike at arming passes in seconds
CACHE_MAX = 4096  # cached verdicts and Ω searches (a gain set's whole table is about 150)

# The verdicts and Ω searches depend only on the gains, the level and the monitor's loop model
# (its context key): one table per process, shared by every monitor (tests build hundreds) and
# filled by one worker, a level at a time.
_VERDICTS: dict[tuple, str] = {}
_SEARCHES: dict[tuple, tuple] = {}
_PENDING: set = set()  # levels asked of the worker and not done yet
_PREFETCH = Prefetch("delay-check")


class DelayMonitor:
    def __init__(self, control):
        self.T = float(control.period)
        self.rho_max = float(control.rho_max)
        self.predicted = bool(control.predictor)
        self.tau_s = float(control.thruster_tau_s)  # the thrusters' spin-up lag, s (modelled by the check)
        self.window: dict[str, deque] = {}
        self.measured_s = math.nan  # the delay the last check used (s)
        self._n = 0
        self._key: float | None = None
        self._warned: set = set()
        # the delay guard
        self.widen = str(control.delay_guard) == "widen"
        self.omega_max = tuple(control.omega_max)
        self.base = float(control.delay_samples)
        self.trust = float(control.predictor_trust_s) / self.T
        self.omegas: dict[str, tuple] | None = None  # the Ω flown while widened (None: configured)
        self.beyond = False  # some axis fails at every Ω up to omega_max
        self.widenings = 0  # times the guard widened Ω (a counter for the GCS)
        self._calm = 0  # consecutive checks the configured gains passed with margin
        # the levels a cycle finds missing are computed beside the loop (autopilot.daemon.prefetch)
        self.prefetch = _PREFETCH
        self._ctx = (self.T, self.rho_max, self.predicted, self.tau_s, self.omega_max)
        self._flown: tuple | None = None  # (configured gains, omegas, the widened GainSet)
        self._armed = False
        self.seen_s = math.nan  # the delay the guard last judged (s)

    def update(self, delays: dict[str, float], gains, armed: bool) -> list[str]:
        """Add one cycle's delays (s per sensor; nan = none yet); returns warnings to raise."""
        if armed != self._armed:  # the guard judges the flight by its own delays, not the start-up's
            self._armed = armed
            self.window.clear()
            self.omegas, self.beyond, self._calm = None, False, 0
        for k, v in delays.items():
            if math.isfinite(v):
                self.window.setdefault(k, deque(maxlen=WINDOW)).append(v)
        self._n += 1
        if self._n % CHECK_EVERY:
            return []
        self._recheck()
        out = self._guard(gains) if self.widen and armed else []
        flying = self.flown(gains)  # widened, the guard's Ω are what is flown (PD+NC is never widened)
        err = self.error(flying, compute=False)  # not judged yet (new gains): the next check says it
        said = (flying, min(self._key or 0.0, MAX_SAMPLES + RESOLUTION))  # beyond 10 samples: said once
        if armed and err and said not in self._warned:
            self._warned.add(said)
            out.append(f"flying gains that fail the sampled-loop check at the measured delay: {err}")
        return out

    def flown(self, gains):
        """The gains to fly: ``gains`` itself, or (widened) the same object while Ω stays."""
        if self.omegas is None:
            return gains
        if self._flown is None or self._flown[0] is not gains or self._flown[1] is not self.omegas:
            self._flown = (gains, self.omegas, with_omegas(gains, self.omegas))
        return self._flown[2]

    @property
    def widened(self) -> bool:
        return self.omegas is not None

    def _needed(self, gains, d: float) -> tuple[dict[str, tuple], tuple[bool, ...]] | None:
        """Ω per law and axis the guard needs at ``d`` samples, rounded up, once the worker has
        searched them (None until then: the cycle never searches)."""
        return self._search(gains, math.ceil(d / GUARD_RESOLUTION - 1e-9), compute=False)

    def _search(self, gains, k: int, compute: bool = True) -> tuple[dict[str, tuple], tuple[bool, ...]] | None:
        """:func:`widened_omegas` at ``k`` guard cells (cached; on a miss computed here, or None
        without ``compute``)."""
        d = k * GUARD_RESOLUTION
        return self._cached(
            _SEARCHES,
            self._search,
            gains,
            k,
            d,
            compute,
            lambda: widened_omegas(gains, self.T, d, self.rho_max, self.omega_max, self.tau_s),
        )

    def _cached(self, table: dict, fn, gains, k: int, d: float, compute: bool, make):
        """``table``'s entry for ``gains`` at ``d`` samples: on a miss ``make()`` here (and kept),
        or without ``compute`` asked of the worker as ``fn(gains, k)`` (None until it is done)."""
        key = (self._ctx, gains, d)
        hit = table.get(key)
        if hit is None and not compute:
            self._ask(fn, gains, k)
            hit = table.get(key)  # there already when the worker runs inline (tests)
        if hit is None and compute:
            if len(table) > CACHE_MAX:
                table.clear()
            hit = table[key] = make()
        return hit

    def _ask(self, fn, gains, k: int) -> None:
        """Have the worker compute ``fn(gains, k)`` (a level the cycle found missing), once. Only
        the levels a flight visits are computed, one at a time: a whole table at once (150
        levels, 0.5 s of CPU idle, seconds on a busy machine) held the GIL against the loop just
        after a gain change, when a ground station arms (a loaded run: "gyro not fresh")."""
        job = (self._ctx, fn.__name__, gains, k)
        if job in _PENDING:
            return
        if len(_PENDING) > CACHE_MAX:
            _PENDING.clear()
        _PENDING.add(job)

        def run() -> None:
            try:
                fn(gains, k)
            finally:
                _PENDING.discard(job)

        self.prefetch.submit(run)

    def _guard(self, gains) -> list[str]:
        if self._key is None:
            return []
        # with the predictor: the lateness every sensor shares (the least p95, the FOG's with its
        # 2 ms latency); the predictor covers each sensor's own latency and rate
        recent = [_percentile(sorted(list(w)[-GUARD_WINDOW:]), 95.0) for w in self.window.values() if w]
        seen_s = self.seen_s = min(recent) if self.predicted else max(recent)
        d_meas = min(seen_s / self.T, MAX_SAMPLES)
        d = guard_delay(d_meas, predicted=self.predicted, trust=self.trust, base=self.base)
        found = self._needed(gains, d)
        if found is None:
            return []  # the worker has not searched this delay yet: the next check acts
        need, beyond = found
        configured = {name: getattr(gains, name).omega for name in LAWS}
        self.beyond = any(beyond)
        dtxt = f"{seen_s * 1e3:.0f} ms ({d:.1f} samples checked)"
        if need != configured:
            self._calm = 0
            cur = self.omegas or configured
            new = {name: tuple(max(a, b) for a, b in zip(cur[name], need[name], strict=True)) for name in LAWS}
            if new == cur:
                return []
            self.omegas = new
            self.widenings += 1
            parts = [  # per axis: old → new Ω, SMC/ISMC (the STATUSTEXT is cut at 200 characters)
                f"{AXES[i]} {cur['smc'][i]:.2g}/{cur['ismc'][i]:.2g}→{new['smc'][i]:.2g}/{new['ismc'][i]:.2g}"
                for i in range(4)
                if new["smc"][i] != cur["smc"][i] or new["ismc"][i] != cur["ismc"][i]
            ]
            tail = "; none stable up to omega_max on " + ",".join(AXES[i] for i in range(4) if beyond[i])
            msg = f"delay guard: Ω widened (SMC/ISMC), delay {dtxt}: {', '.join(parts)}"
            return [msg + (tail if self.beyond else "")]
        if self.omegas is None:
            return []
        d_calm = guard_delay(d_meas + RESTORE_MARGIN, predicted=self.predicted, trust=self.trust, base=self.base)
        calm = self._needed(gains, d_calm)
        if calm is None:
            return []
        self._calm = self._calm + 1 if calm[0] == configured else 0
        if self._calm * CHECK_EVERY * self.T < RESTORE_S - 1e-9:
            return []
        self.omegas, self._calm = None, 0
        return [f"delay guard: configured Ω restored, delay {dtxt}"]

    def percentiles(self) -> dict[str, tuple[float, float]]:
        """(p50, p95) s per sensor over the window."""
        out = {}
        for k, w in self.window.items():
            if w:
                xs = sorted(w)
                out[k] = (_percentile(xs, 50.0), _percentile(xs, 95.0))
        return out

    def _recheck(self) -> None:
        # sorted() of 100 floats, not numpy: this runs every CHECK_EVERY cycles inside the cycle,
        # and three np.percentile pairs were the cycle's p99 (0.3-0.7 ms on the shared machine)
        p95 = [_percentile(sorted(w), 95.0) for w in self.window.values() if w]
        if not p95:
            self._key, self.measured_s = None, math.nan
            return
        self.measured_s = max(p95)
        self._key = math.ceil(self.measured_s / self.T / RESOLUTION - 1e-9) * RESOLUTION

    def error(self, gains, compute: bool = True) -> str:
        """Why ``gains`` fail the check at the measured delay ("" when they pass or nothing is
        measured yet). ``compute=False``: "" too when the worker has not judged them there yet
        (in flight the warning may wait a check; the cycle must not)."""
        if self._key is None:
            return ""
        if self._key > MAX_SAMPLES:
            return f"measured delay {self.measured_s:.2f} s is beyond {MAX_SAMPLES:g} samples"
        why = self._verdict(gains, round(self._key / RESOLUTION), compute)
        if not why:
            return ""
        what = "with the predictor, " if self.predicted else ""
        return f"{what}measured delay {self.measured_s * 1e3:.0f} ms ({self._key:.1f} samples): {why}"

    def _verdict(self, gains, k: int, compute: bool = True) -> str | None:
        """Why ``gains`` fail the sampled-loop check at ``k`` check cells ("" when they pass);
        cached; on a miss computed here, or None without ``compute``."""
        d = k * RESOLUTION

        def judge() -> str:
            try:
                validate_sampled(gains, self.T, d, self.rho_max, predicted=self.predicted, tau_s=self.tau_s)
            except ConfigError as exc:
                return str(exc)
            return ""

        return self._cached(_VERDICTS, self._verdict, gains, k, d, compute, judge)


def _percentile(xs: list[float], q: float) -> float:
    """The q-th percentile of the sorted ``xs``, interpolated linearly (numpy's default)."""
    pos = (len(xs) - 1) * q / 100.0
    i = math.floor(pos)
    j = min(i + 1, len(xs) - 1)
    return xs[i] + (xs[j] - xs[i]) * (pos - i)
