"""Per-thruster health from ``esc.Status`` (pure: no I/O, no clock of its own).

A thruster is judged every control cycle from what its ESC last reported and what we last
commanded it. It is *bad* when any of these holds (the reason names the first one found):

- ``silent``: no status younger than the status timeout; or, sooner, its status is older than
  ``SILENT_PERIODS − ½`` of its own report periods (measured from its statuses' ``seq``) while at
  least ``SIBLING_QUORUM`` of the other ESCs on the bus each delivered ``SILENT_PERIODS`` statuses
  since its last one. The ESCs share one bus and one reader, and a bus delivers in order: fresh
  statuses of its siblings prove the reader is running, so this needs no floor for a sped-up or
  loaded clock. When they all go quiet it is the reader or the bus, and only the timeout (with
  its floor, ``min_timeout``) judges;
- ``over-current``: current above ``max_current_A``;
- ``over-temperature``: temperature above ``max_temperature_c``;
- ``errors``: the ESC's ``error_count`` grew faster than ``max_error_rate`` per second over the
  last second;
- ``rpm``: the reported shaft speed does not follow the command: it lies more than
  ``rpm_tolerance·max_rpm`` outside the band between the commanded speed ``max_rpm·u`` (``u``
  the normalised command) and that speed passed through a first-order lag of ``rpm_tau_s`` (the
  slowest spin-up accepted): any thruster that spins up faster than ``rpm_tau_s`` stays in the
  band, a stuck or stalled one leaves it (``max_rpm = 0`` disables this check, for ESCs that
  report no rpm). A status reflects commands sent *before* it (CAN transport, the ESC's report
  period, our own scheduling), so the band is taken over the command history of
  ``[st.t − L, now]``, ``L = min(max(status_latency_s, min_timeout), timeout)``: a healthy ESC
  is never judged on a command it had not received yet, and a stuck one still leaves the band
  at most ``L`` after the command moved away from it (it fails ``fault_time_s`` later). Unlike
  silence, ``L`` keeps the floor of a sped-up clock (``min_timeout``): a plant that runs behind
  the clock still delivers every status, only later, and nothing on the bus shows how late.
- ``rpm frozen``: the reported rpm stays flat while the command moves. A rotor stuck at its last
  command passes the band check as long as the command only chatters around that speed, which
  with a sliding-mode law near its limits it does for seconds. Over ``W = L + FROZEN_SPAN_S``:
  when the commanded speed and its lagged expected speed (the slowest accepted spin-up,
  ``rpm_tau_s``) over ``[t − W, t − L]`` (``t`` the newest status; after the oldest status
  judged) both span at least ``FROZEN_MIN·max_rpm``, the statuses of ``[t − W, t]`` (which
  reflect those commands, whatever their latency up to ``L``) must span at least ``FROZEN_RATIO`` of that; a
  rotor that follows with any lag up to ``rpm_tau_s`` spans about all of it. A rotor that stands
  (below ``FROZEN_MIN/2·max_rpm``: a command chattering inside the ESC's dead band) is not judged.
- ``rpm lag`` (judged against the siblings): the real command→status delay is estimated from how
  the OTHER rotors follow their commands. Each status is compared with the band of its own
  command history at every candidate delay ``d = k·Δ`` (``Δ = L/LAG_STEPS``, ``k < LAG_CELLS``,
  so delays up to ``LAG_CELLS/LAG_STEPS·L``: a plant running far behind the clock is measured,
  not assumed), giving an off-band residual per delay, averaged per rotor over its recent
  statuses. The delays consistent with the healthy siblings (their summed average residual, or
  their newest statuses' so that a plant falling behind shows at once, within ``LAG_ACCEPT·max_rpm``
  per sibling of its minimum) are the accepted set; a rotor is bad when
  its newest status lies off its band at every accepted delay by more than
  ``max(FOLLOW_MIN·max_rpm, FOLLOW_NOISE·`` the siblings' mean residual there``)``. A stuck
  rotor fails once its command moves away, at the siblings' delay and without the sped-up
  clock's floor; a rotor that follows at the siblings' delay has no residual. With fewer than
  ``FOLLOW_SIBLINGS`` judged siblings it is not judged; siblings whose commands stand accept
  every delay (then only a rotor off its band at every delay is bad). When the rotors all follow
  at a delay longer than ``L`` (a plant far behind the clock), the band and frozen checks take
  that delay as their ``L``: the shortest one their average residual fits (a periodic command
  fits again a period later).
  Part of it, the fast frozen check, is judged on the bus's own timing instead of the floored
  ``L``. Its *reach* R is how old a command a status read now may show: the bus's least latency
  now (the longest of the siblings' newest statuses' shortest fitting delays: a plant behind the
  clock shows there), a read period (the updates' mean interval), the ESC's report period and
  ``FAST_FROZEN_SLACK_S`` of compute and transport. A rotor whose statuses over
  ``[t − R − FAST_FROZEN_SPAN_S, t]`` (at least ``FAST_FROZEN_STATUSES``) move at most
  ``FAST_FROZEN_TOL·max_rpm``, outside the dead band, fails at once when its newest status is
  explained by NO command it may show: every band (command to slowest accepted speed) in force
  over ``[t − R, t]`` lies ``FAST_FROZEN_MIN·max_rpm`` away from its rpm. A command that only
  blipped away for a cycle, or chatters back to the rotor's speed, explains it: a status sampled
  between two commands shows either, so a healthy rotor's statuses may skip one (that is what
  failed healthy pairs in a soak, when the check took the siblings' delay d alone as the reach: d
  ends where the siblings' commands last changed, since a held command fits every delay). The
  check is judged only while the siblings' newest statuses fit a delay (``d`` is not None; a plant
  falling behind does not) and at least ``FOLLOW_SIBLINGS`` healthy siblings moved between each
  pair of its statuses: a stale plant or reader freezes them all together. A stuck ESC reports
  the same rpm; the law (or the probe, with half-periods longer than R) moves its command away.
  The slower ``rpm frozen`` check above also gives way to aliasing: it does not judge a rotor
  whose command sat within ``FROZEN_MIN/2·max_rpm`` of its speed in half or more of the window's
  updates.

A thruster fails when it has been bad for ``fault_time_s`` (silence counts at once: its timeout
or its missing periods are its debounce; so does the rpm lag check once ``FOLLOW_STATUSES``
consecutive statuses are off at every delay the siblings accept) and rejoins when it has been good for
``rejoin_time_s``. While it is out, "good" is stricter for the rpm (``RECOVER_TOLERANCE`` of
``rpm_tolerance``: a rotor stuck at a low speed does not pass for an idle one), and each new
failure doubles its rejoin time (no flapping).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from itertools import islice, pairwise
from typing import Any

import numpy as np

__all__ = ["HealthLimits", "HealthMonitor", "ThrusterHealth"]

FROZEN_SPAN_S = 0.5  # s of command history the rpm must have followed (the frozen check)
FROZEN_MIN = 0.1  # the expected speed must sweep at least this fraction of max_rpm to judge
FROZEN_RATIO = 0.25  # ... and the reported rpm at least this fraction of that sweep
RECOVER_TOLERANCE = 0.1  # of rpm_tolerance while out: 133 rpm of 3800 at 0.35 (a quarter, 332 rpm,
# let a rotor stuck at 292 rpm pass for idle and rejoin, over and over, in a full-stack flight)
SILENT_PERIODS = 3  # report periods a status may be missing while the siblings report
SIBLING_QUORUM = 0.5  # fraction of the other ESCs that must prove the reader runs
LAG_STEPS = 10  # delay cells per latency L (the rpm lag check's resolution, Δ = L/10)
LAG_CELLS = 40  # delays judged: 0..4·L
LAG_EMA = 0.1  # weight of a new status in a rotor's residual-per-delay average
LAG_ACCEPT = 0.02  # of max_rpm per sibling: delays this close to the siblings' best are accepted
FOLLOW_MIN = 0.08  # of max_rpm: the smallest residual judged (304 rpm of 3800)
FOLLOW_NOISE = 4.0  # ... and at least this many times the siblings' mean residual
FOLLOW_SIBLINGS = 3  # judged siblings needed to judge a rotor against them
FOLLOW_STATUSES = 2  # consecutive statuses off at the siblings' delay: the rpm lag check's debounce
FAST_FROZEN_SPAN_S = 0.25  # s: the frozen check's window at the siblings' delay (no clock floor)
FAST_FROZEN_STATUSES = 3  # statuses over it, at least
FAST_FROZEN_MIN = 0.05  # of max_rpm: the command and the slowest accepted rotor must sweep this much
FAST_FROZEN_TOL = 0.005  # of max_rpm (19 rpm of 3800): the most its rpm may move over that window (frozen)
FAST_FROZEN_SLACK_S = 0.1  # s: compute and transport between a cycle and its command reaching the ESC, and
# between a status and its read (the daemon's whole period at 10x: longer is an overrun, and the
# siblings' statuses then do not fit their delay, which stops the check)
_CELLS = np.arange(LAG_CELLS)  # the candidate delays in cells (built once: the check runs every cycle)


@dataclass(frozen=True, slots=True)
class ThrusterHealth:
    """Health of one thruster.

    Attributes
    ----------
    ok : bool
        The thruster may be used by the allocator.
    reason : str
        Why it is not ok ("" when ok; while it waits to rejoin, "recovering: <old reason>").
    since : float
        Time of the last change of ``ok``, s (driver clock); -inf if it never changed.
    """

    ok: bool = True
    reason: str = ""
    since: float = -math.inf


@dataclass(frozen=True, slots=True)
class HealthLimits:
    """Thresholds of :class:`HealthMonitor` (see the module docstring); s, rpm, A, °C, 1/s. No
    defaults here: the driver's options (:class:`drivers.thrusters.base.ThrusterOptions`'s
    health fields, documented and validated there) are the one place they are set."""

    status_timeout_s: float
    max_rpm: float
    rpm_tau_s: float
    rpm_tolerance: float
    max_current_A: float
    max_temperature_c: float
    max_error_rate: float
    fault_time_s: float
    rejoin_time_s: float
    status_latency_s: float


@dataclass(slots=True)
class _Track:
    ok: bool = True
    reason: str = ""
    since: float = -math.inf
    bad_since: float | None = None
    good_since: float | None = None
    rpm_expected: float = 0.0  # max_rpm·u through the slowest accepted spin-up lag
    rpm_command: float = 0.0  # max_rpm·u, now
    t_last: float | None = None
    errors: deque = field(default_factory=deque)  # (t, error_count) of the last second
    failures: int = 0
    # (t, lo, hi, command, expected) rpm per update: the history a status may reflect
    band: deque = field(default_factory=deque)
    rpms: deque = field(default_factory=deque)  # (t, rpm, count) of the distinct statuses of the frozen check's window
    st_t: float | None = None  # receive time of the last status counted
    st_seq: int = 0  # its seq
    count: int = 0  # statuses counted (seq steps; 1 per new status without seq)
    period: float | None = None  # its report period, s (mean of recent statuses)
    snap: tuple | None = None  # every ESC's count when this one's last status was counted
    follow: str = ""  # the rpm lag verdict of the newest status
    sib_delay: float | None = None  # s: the siblings' measured command→status delay (the fast frozen check)
    sib_first: float | None = None  # s: the longest of the siblings' newest statuses' shortest fitting delays
    # its newest statuses' residual at the siblings' delays / the threshold
    offs: deque = field(default_factory=lambda: deque(maxlen=FOLLOW_STATUSES))
    health: ThrusterHealth | None = None  # the last one handed out (reused while unchanged)


class HealthMonitor:
    """Debounced per-thruster health; :meth:`update` once per cycle."""

    def __init__(self, n: int, limits: HealthLimits) -> None:
        self.n = n
        self.limits = limits
        self._tracks = [_Track(errors=deque(), band=deque(maxlen=4096), rpms=deque(maxlen=4096)) for _ in range(n)]
        self._delta = math.nan  # the rpm lag check's cell, s (L/LAG_STEPS)
        self._interval = 0.0  # s between updates (mean of recent ones): how often statuses are read
        self._t_update: float | None = None
        self._status: Sequence[Any] = [None] * n  # the statuses of the update being judged
        self._lag_reset()

    def update(
        self, now: float, status: Sequence[Any], commands: Sequence[float], min_timeout: float = 0.0
    ) -> tuple[ThrusterHealth, ...]:
        """Judge every thruster at ``now`` (s).

        Parameters
        ----------
        now : float
            Time on the clock the statuses are stamped with, s.
        status : sequence of EscStatus or None
            Latest status per thruster (attributes ``t``, ``rpm``, ``current``,
            ``temperature_c``, ``error_count``; ``seq`` if the driver counts them).
        commands : sequence of float
            Normalised command last sent per thruster, in [-1, 1].
        min_timeout : float
            Floor on the status timeout, s (a sped-up clock's scheduling floor).
        """
        lim = self.limits
        if self._t_update is not None and 0.0 < now - self._t_update <= 1.0:
            step = now - self._t_update
            self._interval = step if self._interval == 0.0 else self._interval + 0.2 * (step - self._interval)
        self._t_update = now
        timeout = max(lim.status_timeout_s, min_timeout)
        latency = min(max(lim.status_latency_s, min_timeout), timeout)
        delta = latency / LAG_STEPS
        if delta != self._delta:
            self._delta = delta
            self._lag_reset()
        tracks = self._tracks
        new = []
        keep = max(timeout, FROZEN_SPAN_S) + LAG_CELLS * delta
        for i, tr in enumerate(tracks):
            u = float(commands[i]) if i < len(commands) else 0.0
            dt = 0.0 if tr.t_last is None else max(0.0, now - tr.t_last)
            tr.t_last = now
            a = 1.0 if lim.rpm_tau_s <= 0 else 1.0 - math.exp(-dt / lim.rpm_tau_s)
            tr.rpm_command = lim.max_rpm * u
            tr.rpm_expected += (tr.rpm_command - tr.rpm_expected) * a
            self._remember(now, tr, keep)
            if self._count(status[i], tr, timeout):
                new.append(i)
        if lim.max_rpm > 0:
            self._cell(now, delta)
            if new:
                self._residual(new, [status[i] for i in new], delta)
        counts = tuple(tr.count for tr in tracks)
        for i in new:
            tracks[i].snap = counts
        if lim.max_rpm > 0 and new:
            self._follow(now, new, [status[i] for i in new], timeout, delta)
        self._status = status  # the fast frozen check compares a rotor with its siblings' statuses
        out = []
        for i, tr in enumerate(tracks):
            st = status[i]
            reason = self._judge(now, i, st, tr, timeout, max(latency, self._lag), counts)
            self._debounce(now, tr, reason)
            h = tr.health
            if h is None or h.ok is not tr.ok or h.reason != tr.reason or h.since != tr.since:
                h = tr.health = ThrusterHealth(tr.ok, tr.reason, tr.since)  # a new one only on a change
            out.append(h)
        return tuple(out)

    @staticmethod
    def _count(st, tr: _Track, timeout: float) -> bool:
        """Count a new status (its ``seq`` steps, or 1) and its report period; True if new."""
        if st is None or st.t == tr.st_t:
            return False
        seq = int(getattr(st, "seq", 0))
        n = seq - tr.st_seq if seq > tr.st_seq else 1
        if tr.st_t is not None and 0.0 < st.t - tr.st_t <= timeout:
            sample = (st.t - tr.st_t) / n
            tr.period = sample if tr.period is None else tr.period + 0.2 * (sample - tr.period)
        tr.st_t, tr.st_seq, tr.count = st.t, seq, tr.count + n
        return True

    @staticmethod
    def _sibling_silent(now: float, me: int, st, tr: _Track, counts: tuple) -> bool:
        """Missing for SILENT_PERIODS of its periods while a quorum of its siblings reported."""
        if tr.period is None or tr.snap is None or now - st.t < (SILENT_PERIODS - 0.5) * tr.period:
            return False
        proved = sum(1 for j, c in enumerate(counts) if j != me and c - tr.snap[j] >= SILENT_PERIODS)
        return proved >= max(1, math.ceil(SIBLING_QUORUM * (len(counts) - 1)))

    @staticmethod
    def _remember(now: float, tr: _Track, keep: float) -> None:
        """Record this update's band; drop what no status young enough to be judged can reflect
        (the entry in force at ``now − keep`` stays: it is the command at the window's start)."""
        q = tr.band
        c, e = tr.rpm_command, tr.rpm_expected
        q.append((now, e, c, c, e) if e < c else (now, c, e, c, e))  # (t, lo, hi, command, expected): sorted
        while len(q) > 1 and q[1][0] <= now - keep:
            q.popleft()

    @staticmethod
    def _band(tr: _Track, start: float) -> tuple[float, float]:
        """rpm band of the commands in force over [start, now]: the entry in force at ``start``
        and every later one."""
        lo, hi = math.inf, -math.inf
        for t, a, b, _, _ in reversed(tr.band):
            if a < lo:  # min/max without the calls (this runs for 8 thrusters every cycle)
                lo = a
            if b > hi:
                hi = b
            if t <= start:
                break
        return lo, hi

    def _lag_reset(self) -> None:
        """Forget the rpm lag check's history (a new cell size)."""
        r, n = LAG_CELLS + 4, self.n
        self._lag = 0.0  # the shortest delay the rotors follow at, s (0: their commands stand)
        self._cell_lo = np.full((n, r), np.inf)  # per rotor and time cell of Δ: the band's lo, rpm
        self._cell_hi = np.full((n, r), -np.inf)  # ... and hi
        self._cell_num = np.full(r, -1, dtype=np.int64)  # the cell's number (time / Δ)
        self._cell_last: int | None = None
        self._cell_prev = (np.zeros(n), np.zeros(n))  # the previous update's band: in force at a new cell's start
        self._resid = np.full((n, LAG_CELLS), np.nan)  # off-band residual per delay of the newest status, rpm
        self._resid_avg = np.full((n, LAG_CELLS), np.nan)  # ... averaged over recent statuses
        self._n_resid = np.zeros(n, dtype=np.int64)  # statuses averaged

    def _cell(self, now: float, delta: float) -> None:
        """Record this update's bands in the time cell of ``now`` (a new cell starts with the
        band in force at its start; cells the updates skipped hold it too)."""
        r = LAG_CELLS + 4
        c, e = (np.array([getattr(tr, k) for tr in self._tracks]) for k in ("rpm_command", "rpm_expected"))
        lo, hi = np.minimum(c, e), np.maximum(c, e)
        n = math.floor(now / delta)
        last = self._cell_last
        if last is None or n > last:
            plo, phi = (lo, hi) if last is None else self._cell_prev
            for m in range(n if last is None else max(last + 1, n - r + 1), n + 1):
                self._cell_lo[:, m % r], self._cell_hi[:, m % r], self._cell_num[m % r] = plo, phi, m
            self._cell_last = last = n
        k = last % r
        self._cell_lo[:, k] = np.minimum(self._cell_lo[:, k], lo)
        self._cell_hi[:, k] = np.maximum(self._cell_hi[:, k], hi)
        self._cell_prev = (lo, hi)

    def _residual(self, rows: list[int], sts: list, delta: float) -> None:
        """Off-band residual of the new statuses ``sts`` of rotors ``rows`` at every candidate
        delay (NaN where no history), and its running average."""
        r = LAG_CELLS + 4
        ms = np.array([math.floor(st.t / delta) for st in sts])[:, None] - _CELLS
        k = ms % r  # a cell holds the band in force at its start and every later one in it
        rpm = np.array([float(st.rpm) for st in sts])[:, None]
        ix = np.array(rows)[:, None]
        off = np.maximum(np.maximum(self._cell_lo[ix, k] - rpm, rpm - self._cell_hi[ix, k]), 0.0)
        off[self._cell_num[k] != ms] = np.nan
        avg = self._resid_avg[rows]
        with np.errstate(invalid="ignore"):
            avg = np.where(np.isnan(avg), off, np.where(np.isnan(off), avg, avg + LAG_EMA * (off - avg)))
        self._resid[rows], self._resid_avg[rows] = off, avg
        self._n_resid[rows] += 1

    def _follow(self, now: float, rows: list[int], sts: list, timeout: float, delta: float) -> None:
        """The ``rpm lag`` check (module docstring) of the new statuses ``sts`` of rotors ``rows``,
        each against the other judged rotors (ok, reporting, with enough statuses averaged); and
        the shortest delay they all follow at (``_lag``)."""
        lim = self.limits
        tracks = self._tracks
        judged = np.array([tr.ok and tr.st_t is not None and now - tr.st_t <= timeout for tr in tracks]) & (
            self._n_resid >= 5
        )
        n_all = int(judged.sum())
        verdicts = [""] * len(rows)
        if n_all >= FOLLOW_SIBLINGS:
            mine_in = judged[rows][:, None]
            n = (n_all - mine_in[:, 0]).astype(float)
            tol = (n * LAG_ACCEPT * lim.max_rpm)[:, None]
            accepted = np.zeros((len(rows), LAG_CELLS), dtype=bool)
            noise = np.zeros(len(rows))
            own_resid = self._resid[rows]
            # near the best of the siblings' average residual, or of their newest statuses' (a plant
            # that falls behind shows there at once)
            # np.fmin/fmax.reduce: what np.nanmin/nanmax compute for an array, without their wrapper
            # and its all-NaN warning (rows with no history yet), so no catch_warnings per cycle
            with np.errstate(invalid="ignore"):
                avg_sum = self._resid_avg[judged].sum(axis=0)
                self._lag = self._shortest_lag(avg_sum, n_all, delta)
                for total, own in (
                    (avg_sum, self._resid_avg[rows]),
                    (self._resid[judged].sum(axis=0), own_resid),
                ):
                    sib = total[None, :] - np.where(mine_in, own, 0.0)
                    best = np.fmin.reduce(sib, axis=1)
                    accepted |= sib <= (best[:, None] + tol)
                    noise = np.fmax(noise, best / n)
            mine = np.where(accepted & ~np.isnan(own_resid), own_resid, np.inf).min(axis=1)
            ratio = np.where(
                np.isfinite(mine) & (n >= FOLLOW_SIBLINGS),
                mine / np.fmax(FOLLOW_MIN * lim.max_rpm, FOLLOW_NOISE * noise),
                0.0,
            )
            # per rotor, its newest status's best residual at delays up to each cell (NaN: no history)
            best_upto = np.minimum.accumulate(np.nan_to_num(self._resid, nan=np.inf), axis=1)
            # per rotor, the shortest delay its newest status fits at (cells; -1: none): the bus's
            # latency is at least that for every status on it (they share one bus and one reader)
            fits = best_upto <= LAG_ACCEPT * lim.max_rpm
            need = np.where(fits.any(axis=1), fits.argmax(axis=1), -1)
            for j, (i, r_j) in enumerate(zip(rows, ratio.tolist(), strict=True)):
                d = self._sibling_delay(accepted[j], n[j], delta)
                if d is not None:  # their newest statuses must fit it too (a plant falling behind does not)
                    fit = best_upto[:, round(d / delta) - 1]
                    sib = judged & np.isfinite(fit)
                    sib[i] = False
                    if not (sib.any() and fit[sib].mean() <= LAG_ACCEPT * lim.max_rpm):
                        d = None
                tracks[i].sib_delay = d
                # the longest of the siblings' shortest fits: the bus's latency now, at least
                if d is None:
                    tracks[i].sib_first = None
                else:
                    sib = judged.copy()
                    sib[i] = False
                    tracks[i].sib_first = float(max(0, need[sib].max(initial=0))) * delta
                q = tracks[i].offs
                q.append(r_j)
                last = list(q)
                if len(last) < FOLLOW_STATUSES or min(last) <= 1.0:
                    continue
                ks = np.flatnonzero(accepted[j])
                verdicts[j] = (
                    f"rpm lag: {sts[j].rpm} does not follow the command at the siblings' delay "
                    f"{ks[0] * delta:.2f}..{ks[-1] * delta:.2f} s (off by {mine[j]:.0f} rpm)"
                )
        else:
            self._lag = 0.0
            for i in rows:
                tracks[i].offs.append(0.0)
                tracks[i].sib_delay = tracks[i].sib_first = None
        for i, v in zip(rows, verdicts, strict=True):
            tracks[i].follow = v

    @staticmethod
    def _sibling_delay(accepted: np.ndarray, n: float, delta: float) -> float | None:
        """The longest delay of the first run of delays the siblings accept, s (the fast frozen
        check judges commands at least that old); None when they are too few or accept every
        delay (their commands stand: no delay is measured)."""
        if n < FOLLOW_SIBLINGS or accepted.all() or not accepted.any():
            return None
        k = int(np.flatnonzero(accepted)[0])
        while k + 1 < len(accepted) and accepted[k + 1]:
            k += 1
        return (k + 1) * delta

    def _shortest_lag(self, total, n: int, delta: float) -> float:
        """The shortest delay the rotors follow at by their summed average residual ``total`` over
        ``n`` rotors, s (0 when their commands stand and every delay fits): the band and frozen
        checks take it when it exceeds L. A periodic command fits again a period later."""
        if not np.isfinite(total).any():
            return 0.0
        tol = n * LAG_ACCEPT * self.limits.max_rpm
        best = float(np.fmin.reduce(total))
        if not np.fmax.reduce(total) > best + tol:
            return 0.0
        return (int(np.flatnonzero(total <= best + tol)[0]) + 1) * delta

    def _frozen(self, now: float, st, tr: _Track, latency: float) -> str:
        """The ``rpm frozen`` check (module docstring); "" when it passes or cannot judge."""
        lim = self.limits
        w = latency + FROZEN_SPAN_S
        q = tr.rpms
        if not q or q[-1][0] != st.t:
            q.append((st.t, st.rpm, tr.count))
        # the window ends at the newest status, not now: a status that has not come yet shows nothing
        while q and q[0][0] < st.t - w:
            q.popleft()
        if len(q) < 3 or q[-1][0] - q[0][0] < 0.5 * FROZEN_SPAN_S:
            return ""  # too few statuses over the window to tell
        start = max(st.t - w, q[0][0])  # no command older than the oldest status judged
        c_lo = e_lo = math.inf
        c_hi = e_hi = -math.inf
        t_judged = st.t - latency
        seen = 0  # band entries walked, newest first
        for t, _, _, c, e in reversed(tr.band):
            seen += 1
            if t <= t_judged:  # what the newest status reflects, whatever its latency up to L (min/max by hand)
                if c < c_lo:
                    c_lo = c
                if c > c_hi:
                    c_hi = c
                if e < e_lo:
                    e_lo = e
                if e > e_hi:
                    e_hi = e
            if t <= start:
                break
        # the command must move (a quick rotor settles while the slow expected speed still drifts)
        # and the slowest accepted rotor would follow it by the expected speed's sweep
        sweep = min(c_hi - c_lo, e_hi - e_lo)
        if not sweep >= FROZEN_MIN * lim.max_rpm:
            return ""
        r_lo, r_hi = min(x[1] for x in q), max(x[1] for x in q)
        if r_hi - r_lo >= FROZEN_RATIO * sweep or max(abs(r_lo), abs(r_hi)) < 0.5 * FROZEN_MIN * lim.max_rpm:
            return ""  # it follows; or it stands (the ESC's dead band; a rotor stuck there pushes ~nothing)
        # last, as it fails most rarely: the command sat within margin of the rotor's speed in half
        # the updates or more, and a status sampled there shows it (aliasing, not a fault)
        r_mid, margin = 0.5 * (r_lo + r_hi), 0.5 * FROZEN_MIN * lim.max_rpm
        judged = [(lo, hi) for t, lo, hi, _, _ in islice(reversed(tr.band), seen) if t <= t_judged]
        near = sum(1 for lo, hi in judged if lo - margin <= r_mid <= hi + margin)
        if 2 * near >= len(judged):
            return ""
        return f"rpm frozen at {st.rpm} while the command swept {e_lo:.0f}..{e_hi:.0f}"

    def _siblings_moving(self, me: int, times: list[float]) -> bool:
        """Between every two of rotor ``me``'s statuses at ``times`` (s), at least FOLLOW_SIBLINGS
        other healthy rotors' rpm moved by more than FAST_FROZEN_TOL: a plant or a reader that
        stands (stale statuses) freezes them all together, a stuck rotor alone."""
        tol = FAST_FROZEN_TOL * self.limits.max_rpm
        moved = [0] * (len(times) - 1)
        for j, tr in enumerate(self._tracks):
            st = self._status[j]
            if j == me or st is None or not tr.ok:
                continue
            pts = [x[:2] for x in tr.rpms if x[0] != st.t]
            pts.append((st.t, st.rpm))
            at = []
            for t in times:  # its rpm as of each of my statuses (its newest status not after it)
                v = None
                for ts, r in pts:
                    if ts > t:
                        break
                    v = r
                at.append(v)
            for k in range(len(moved)):
                a, b = at[k], at[k + 1]
                if a is not None and b is not None and abs(b - a) > tol:
                    moved[k] += 1
        return all(m >= FOLLOW_SIBLINGS for m in moved)

    @staticmethod
    def _lateness(tr: _Track) -> float:
        """How much later than its usual the newest status came, s (it waited on the bus, or the
        reader was late): on the line ``t = base + count·p`` of its ESC's report period ``p`` (the
        median step between the statuses of the frozen check's window) through the earliest of
        them, the newest one's lag behind the line minus their median lag; 0 before two."""
        q = tr.rpms
        steps = sorted((b[0] - a[0]) / (b[2] - a[2]) for a, b in pairwise(q) if b[2] > a[2])
        if not steps:
            return 0.0
        p = steps[len(steps) // 2]  # the period: the median step (a late status lengthens one or two)
        lags = [t - c * p for t, _, c in q]
        base = min(lags)
        late = sorted(x - base for x in lags)
        return max(0.0, lags[-1] - base - late[len(late) // 2])

    def _frozen_fast(self, i: int, st, tr: _Track, d: float) -> str:
        """The fast frozen check (module docstring) at the siblings' delay ``d`` (s); "" when it
        passes or cannot judge. Needs the statuses recorded by :meth:`_frozen` first."""
        lim = self.limits
        # how old a command a status read now may show (its reach): the bus's least latency (the
        # shortest delay the siblings accept: a plant behind the clock shows there), then the
        # newest status up to a report period old, the newest command the ESC had then up to a
        # read (command) period older, and FAST_FROZEN_SLACK_S of compute and transport. Not d:
        # the siblings' accepted delays end where their commands last changed (a held command fits
        # every delay), so d measures that age more than the bus's latency; it gates the check
        # (None while the siblings' newest statuses fit no delay: a plant falling behind)
        # the newest statuses that stay within tol of each other (a healthy rotor moves: a status or
        # two), before the reach, which costs more: the check needs FAST_FROZEN_STATUSES of them
        # since the window's start and none since then outside them
        tol = FAST_FROZEN_TOL * lim.max_rpm
        run: list[tuple[float, float]] = []  # (t, rpm) newest first
        r_lo = r_hi = float(st.rpm)
        older = None  # the time of the status before the run
        for t, v, _ in reversed(tr.rpms):
            lo, hi = min(r_lo, v), max(r_hi, v)
            if hi - lo > tol:
                older = t
                break
            r_lo, r_hi = lo, hi
            run.append((t, v))
        if len(run) < FAST_FROZEN_STATUSES:
            return ""
        period = tr.period if tr.period is not None else self._interval
        reach = (tr.sib_first or 0.0) + self._interval + period + FAST_FROZEN_SLACK_S + self._lateness(tr)
        cut = st.t - reach - FAST_FROZEN_SPAN_S
        if older is not None and older >= cut:
            return ""  # it moved inside the window
        run = [x for x in run if x[0] >= cut]
        times = [t for t, _ in run]
        if len(times) < FAST_FROZEN_STATUSES:
            return ""
        rpms = [float(st.rpm)] + [v for _, v in run]
        r_lo, r_hi = min(rpms), max(rpms)
        if max(abs(r_lo), abs(r_hi)) < 0.5 * FROZEN_MIN * lim.max_rpm:
            return ""  # it stands (the ESC's dead band)
        # the newest status must be explained by no command it may show: every band (command to
        # its slowest accepted spin-up) in force over [st.t − reach, st.t] lies FAST_FROZEN_MIN away
        # from its rpm. A command that only blipped away, or chatters back to the rotor's speed,
        # explains it: a status sampled between two commands shows either (aliasing, not a fault).
        # A band entry holds the command sent at the previous update (the entry before it).
        r, margin = 0.5 * (r_lo + r_hi), FAST_FROZEN_MIN * lim.max_rpm
        band, start = tr.band, st.t - reach
        c_lo = math.inf
        c_hi = -math.inf
        for k in range(len(band) - 1, 0, -1):
            sent = band[k - 1][0]
            if sent > st.t:
                continue
            _, lo, hi, c, _ = band[k]
            if lo - margin <= r <= hi + margin:
                return ""  # this command explains it
            c_lo, c_hi = min(c_lo, c), max(c_hi, c)
            if sent <= start:  # the one in force at the reach's start: done
                break
        else:
            return ""  # no history back to the reach's start
        if not self._siblings_moving(i, times):
            return ""  # they all stand: the plant or the reader, not this rotor
        return f"frozen at {st.rpm} while every command it may show was {c_lo:.0f}..{c_hi:.0f}"

    def _judge(self, now: float, i: int, st, tr: _Track, timeout: float, latency: float, counts: tuple) -> str:
        lim = self.limits
        if st is None or now - st.t > timeout or self._sibling_silent(now, i, st, tr, counts):
            return "silent"
        if st.current > lim.max_current_A:
            return f"over-current {st.current:.1f} A"
        if st.temperature_c > lim.max_temperature_c:
            return f"over-temperature {st.temperature_c:.0f} C"
        q = tr.errors
        if not q or q[-1][0] != st.t:
            q.append((st.t, st.error_count))
        while len(q) > 1 and q[0][0] < st.t - 1.0:
            q.popleft()
        span = q[-1][0] - q[0][0]
        if span > 0 and (q[-1][1] - q[0][1]) / max(span, 0.5) > lim.max_error_rate:
            return f"ESC errors +{q[-1][1] - q[0][1]}"
        if lim.max_rpm <= 0:
            return ""
        # frozen first: its window must see every status (it was fed only after a passing band check)
        frozen = self._frozen(now, st, tr, latency)
        if tr.follow:  # judged on its statuses already: it fails at once, the others after fault_time
            return tr.follow
        d = tr.sib_delay
        if d is not None and d + FAST_FROZEN_SPAN_S <= latency + FROZEN_SPAN_S:
            fast = self._frozen_fast(i, st, tr, d)
            if fast:  # its window of statuses is its debounce, as the rpm lag check's
                return f"rpm lag: {fast} at the siblings' delay {d:.2f} s"
        if frozen:
            return frozen
        lo, hi = self._band(tr, st.t - latency)
        off = max(lo - st.rpm, st.rpm - hi, 0.0)
        tol = lim.rpm_tolerance * (1.0 if tr.ok else RECOVER_TOLERANCE)
        if off > tol * lim.max_rpm:
            return f"rpm {st.rpm} does not follow the command ({lo:.0f}..{hi:.0f} expected)"
        return ""

    def _debounce(self, now: float, tr: _Track, reason: str) -> None:
        lim = self.limits
        if reason:
            tr.good_since = None
            if tr.bad_since is None:
                tr.bad_since = now
            at_once = reason == "silent" or reason.startswith("rpm lag")  # their statuses are their debounce
            if tr.ok and (at_once or now - tr.bad_since >= lim.fault_time_s):
                tr.ok, tr.reason, tr.since = False, reason, now
                tr.failures += 1
            elif not tr.ok:
                tr.reason = reason
            return
        tr.bad_since = None
        if tr.ok:
            return
        if tr.good_since is None:
            tr.good_since = now
            tr.reason = "recovering: " + tr.reason.removeprefix("recovering: ")
        if now - tr.good_since >= lim.rejoin_time_s * 2.0 ** (tr.failures - 1):
            tr.ok, tr.reason, tr.since = True, "", now
