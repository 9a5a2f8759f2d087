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

A thruster fails when it has been bad for ``fault_time_s`` (silence counts at once: its timeout
or its missing periods are its debounce) and rejoins when it has been good for
``rejoin_time_s``. While it is out, "good" is stricter for the rpm (``RECOVER_TOLERANCE`` of
``rpm_tolerance``: a rotor stuck at a low speed does not pass for an idle one), and each new
failure doubles its rejoin time (no flapping).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

__all__ = ["HealthLimits", "HealthMonitor", "ThrusterHealth"]

FROZEN_SPAN_S = 0.5  # s of command history the rpm must have followed (the frozen check)
FROZEN_MIN = 0.1  # the expected speed must sweep at least this fraction of max_rpm to judge
FROZEN_RATIO = 0.25  # ... and the reported rpm at least this fraction of that sweep
RECOVER_TOLERANCE = 0.1  # of rpm_tolerance while out: 133 rpm of 3800 at 0.35 (a quarter, 332 rpm,
# let a rotor stuck at 292 rpm pass for idle and rejoin, over and over, in a full-stack flight)
SILENT_PERIODS = 3  # report periods a status may be missing while the siblings report
SIBLING_QUORUM = 0.5  # fraction of the other ESCs that must prove the reader runs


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
    """Thresholds of :class:`HealthMonitor` (see the module docstring); s, rpm, A, °C, 1/s."""

    status_timeout_s: float = 0.5
    max_rpm: float = 3800.0
    rpm_tau_s: float = 0.2
    rpm_tolerance: float = 0.35
    max_current_A: float = 40.0
    max_temperature_c: float = 90.0
    max_error_rate: float = 5.0
    fault_time_s: float = 0.2
    rejoin_time_s: float = 3.0
    status_latency_s: float = 0.2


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
    rpms: deque = field(default_factory=deque)  # (t, rpm) of the distinct statuses of the frozen check's window
    st_t: float | None = None  # receive time of the last status counted
    st_seq: int = 0  # its seq
    count: int = 0  # statuses counted (seq steps; 1 per new status without seq)
    period: float | None = None  # its report period, s (mean of recent statuses)
    snap: tuple | None = None  # every ESC's count when this one's last status was counted
    health: ThrusterHealth | None = None  # the last one handed out (reused while unchanged)


class HealthMonitor:
    """Debounced per-thruster health; :meth:`update` once per cycle."""

    def __init__(self, n: int, limits: HealthLimits) -> None:
        self.n = n
        self.limits = limits
        self._tracks = [_Track(errors=deque(), band=deque(maxlen=4096), rpms=deque(maxlen=4096)) for _ in range(n)]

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
        timeout = max(lim.status_timeout_s, min_timeout)
        latency = min(max(lim.status_latency_s, min_timeout), timeout)
        tracks = self._tracks
        new = []
        for i, tr in enumerate(tracks):
            u = float(commands[i]) if i < len(commands) else 0.0
            dt = 0.0 if tr.t_last is None else max(0.0, now - tr.t_last)
            tr.t_last = now
            a = 1.0 if lim.rpm_tau_s <= 0 else 1.0 - math.exp(-dt / lim.rpm_tau_s)
            tr.rpm_command = lim.max_rpm * u
            tr.rpm_expected += (tr.rpm_command - tr.rpm_expected) * a
            self._remember(now, tr, max(timeout, FROZEN_SPAN_S) + latency)
            if self._count(status[i], tr, timeout):
                new.append(i)
        counts = tuple(tr.count for tr in tracks)
        for i in new:
            tracks[i].snap = counts
        out = []
        for i, tr in enumerate(tracks):
            st = status[i]
            reason = self._judge(now, i, st, tr, timeout, latency, counts)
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

    def _frozen(self, now: float, st, tr: _Track, latency: float) -> str:
        """The ``rpm frozen`` check (module docstring); "" when it passes or cannot judge."""
        lim = self.limits
        w = latency + FROZEN_SPAN_S
        q = tr.rpms
        if not q or q[-1][0] != st.t:
            q.append((st.t, st.rpm))
        # the window ends at the newest status, not now: a status that has not come yet shows nothing
        while q and q[0][0] < st.t - w:
            q.popleft()
        if len(q) < 3 or q[-1][0] - q[0][0] < 0.5 * FROZEN_SPAN_S:
            return ""  # too few statuses over the window to tell
        start = max(st.t - w, q[0][0])  # no command older than the oldest status judged
        c_lo = e_lo = math.inf
        c_hi = e_hi = -math.inf
        t_judged = st.t - latency
        for t, _, _, c, e in reversed(tr.band):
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
        r = [v for _, v in q]
        if max(r) - min(r) >= FROZEN_RATIO * sweep or max(abs(v) for v in r) < 0.5 * FROZEN_MIN * lim.max_rpm:
            return ""  # it follows; or it stands (the ESC's dead band; a rotor stuck there pushes ~nothing)
        return f"rpm frozen at {st.rpm} while the command swept {e_lo:.0f}..{e_hi:.0f}"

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
            if tr.ok and (reason == "silent" or now - tr.bad_since >= lim.fault_time_s):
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
