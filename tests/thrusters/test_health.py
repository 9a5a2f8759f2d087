"""Per-thruster health from esc.Status: each fault signature, the debounce and the rejoin."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from drivers.thrusters.base import EscStatus
from drivers.thrusters.health import FROZEN_SPAN_S, SILENT_PERIODS, HealthLimits, HealthMonitor

LIM = HealthLimits(
    status_timeout_s=0.5,
    max_rpm=3800.0,
    rpm_tau_s=0.2,
    rpm_tolerance=0.35,
    max_current_A=40.0,
    max_temperature_c=90.0,
    max_error_rate=5.0,
    fault_time_s=0.2,
    rejoin_time_s=1.0,
    status_latency_s=0.2,
)


def good(t, u=0.0, **kw):
    return EscStatus(t=t, rpm=int(3800 * u), voltage=16.0, current=1.0, temperature_c=20.0, error_count=0, **kw)


def run(mon, t0, t1, status_of, u=0.0, dt=0.1):
    """Update every dt from t0 to t1 with thruster 0's status ``status_of(t)``, others good."""
    t, h = t0, None
    while t <= t1 + 1e-9:
        st = [status_of(t)] + [good(t, u)] * 7
        h = mon.update(t, st, [u] * 8)
        t += dt
    return h, t


@pytest.fixture
def mon():
    m = HealthMonitor(8, LIM)
    run(m, 0.0, 2.0, lambda t: good(t))
    return m


def test_healthy_thrusters_stay_ok(mon):
    h, _ = run(mon, 2.1, 5.0, lambda t: good(t))
    assert all(x.ok for x in h)


def test_silence_of_every_esc_fails_at_the_status_timeout(mon):
    """All quiet at once (the reader or the bus): no sibling proves anything, the timeout judges."""
    for t in (2.1, 2.2, 2.3, 2.4):
        h = mon.update(t, [good(2.0)] * 8, [0.0] * 8)
        assert all(x.ok for x in h), t  # 0.4 s old: still within the timeout
    h = mon.update(2.6, [good(2.0)] * 8, [0.0] * 8)
    assert not h[0].ok and h[0].reason == "silent" and h[0].since == pytest.approx(2.6)


def test_one_silent_esc_among_reporting_siblings_fails_after_its_missing_periods():
    """Its siblings' statuses keep arriving: silent after SILENT_PERIODS of its 0.1 s periods,
    long before the 0.5 s timeout (and its floor: min_timeout)."""
    m = HealthMonitor(8, LIM)
    for k in range(21):
        m.update(k / 10, [good(k / 10)] * 8, [0.0] * 8, 5.0)
    for k in range(21, 20 + SILENT_PERIODS):
        h = m.update(k / 10, [good(2.0)] + [good(k / 10)] * 7, [0.0] * 8, 5.0)
        assert h[0].ok, k
    h = m.update(2.0 + SILENT_PERIODS / 10, [good(2.0)] + [good(2.0 + SILENT_PERIODS / 10)] * 7, [0.0] * 8, 5.0)
    assert not h[0].ok and h[0].reason == "silent" and all(x.ok for x in h[1:])


@pytest.mark.parametrize(
    ("bad", "word"), [(dict(current=55.0), "over-current"), (dict(temperature_c=120.0), "over-temperature")]
)
def test_over_limits_fail_after_the_fault_time(mon, bad, word):
    h, _ = run(mon, 2.1, 2.2, lambda t: replace(good(t), **bad))
    assert h[0].ok  # bad for 0.1 s < fault_time_s
    h, _ = run(mon, 2.3, 2.4, lambda t: replace(good(t), **bad))
    assert not h[0].ok and word in h[0].reason


def test_error_count_growth_fails(mon):
    h, _ = run(mon, 2.1, 3.5, lambda t: replace(good(t), error_count=int(20 * (t - 2.0))))  # 20 errors/s
    assert not h[0].ok and "errors" in h[0].reason


def test_a_constant_error_count_is_not_a_fault(mon):
    h, _ = run(mon, 2.1, 4.0, lambda t: replace(good(t), error_count=1234))
    assert h[0].ok


def test_rpm_that_does_not_follow_the_command_fails(mon):
    # thruster 0 stuck at zero rpm while commanded 0.8 (others follow)
    h, _ = run(mon, 2.1, 2.3, lambda t: good(t, 0.0), u=0.8)
    assert h[0].ok  # the expected rpm spins up with rpm_tau_s: no fault at once
    h, _ = run(mon, 2.4, 3.0, lambda t: good(t, 0.0), u=0.8)
    assert not h[0].ok and "rpm" in h[0].reason


def test_rpm_check_disabled_with_max_rpm_zero():
    m = HealthMonitor(8, replace(LIM, max_rpm=0.0))
    h, _ = run(m, 0.0, 3.0, lambda t: good(t, 0.0), u=0.8)
    assert h[0].ok


def test_a_failed_thruster_rejoins_only_after_the_rejoin_time(mon):
    h, t = run(mon, 2.1, 3.0, lambda t: replace(good(t), current=55.0))
    assert not h[0].ok
    h, t = run(mon, t, t + 0.8, lambda t: good(t))
    assert not h[0].ok and h[0].reason.startswith("recovering")
    h, t = run(mon, t, t + 0.3, lambda t: good(t))
    assert h[0].ok and h[0].reason == ""


def test_a_thruster_spinning_up_faster_than_the_assumed_lag_is_not_a_fault():
    """Full reversal with an rpm that follows at once (a quicker spin-up than rpm_tau_s): in the
    band between command and lagged command, never a fault (the SITL's 0.05 s thrusters were
    failed for it before)."""
    m = HealthMonitor(8, LIM)
    run(m, 0.0, 2.0, lambda t: good(t, -0.9), u=-0.9, dt=0.05)
    h, _ = run(m, 2.05, 4.0, lambda t: good(t, 0.9), u=0.9, dt=0.05)
    assert all(x.ok for x in h) and h[0].since == -float("inf")


def test_a_rotor_stuck_at_low_speed_does_not_rejoin_when_idle(mon):
    # stuck at 600 rpm: fails while commanded 0.8, then commanded 0 (out of the allocation)
    h, t = run(mon, 2.1, 3.0, lambda t: replace(good(t), rpm=600), u=0.8)
    assert not h[0].ok
    h, t = run(mon, t, t + 5.0, lambda t: replace(good(t), rpm=600), u=0.0)
    assert not h[0].ok  # 600 rpm is within rpm_tolerance of idle, not within a quarter of it


def test_a_rotor_stuck_just_above_idle_does_not_rejoin(mon):
    """The full-stack fault-thruster-stuck flight: a rotor frozen at 292 rpm (7.7 % of max_rpm)
    was failed, passed for idle while out of the allocation (commanded 0), rejoined and was
    failed again, three times, and the surge error grew 3.7x."""
    h, t = run(mon, 2.1, 3.0, lambda t: replace(good(t), rpm=292), u=0.8)
    assert not h[0].ok
    h, t = run(mon, t, t + 5.0, lambda t: replace(good(t), rpm=292), u=0.0)
    assert not h[0].ok
    h, t = run(mon, t, t + 1.5, lambda t: good(t))  # it really recovered: idle reads 0 rpm
    assert h[0].ok


def test_each_new_failure_doubles_the_rejoin_time(mon):
    h, t = run(mon, 2.1, 2.6, lambda t: replace(good(t), current=55.0))
    h, t = run(mon, t, t + 1.05, lambda t: good(t))
    assert h[0].ok  # first failure: rejoin_time_s = 1 s
    h, t = run(mon, t, t + 0.5, lambda t: replace(good(t), current=55.0))
    assert not h[0].ok
    h, t = run(mon, t, t + 1.5, lambda t: good(t))
    assert not h[0].ok  # second failure: 2 s
    h, t = run(mon, t, t + 0.6, lambda t: good(t))
    assert h[0].ok


def chatter(t, hold=1, dt=0.1):
    """A command that changes sign every ``hold`` cycles (a sliding-mode law at its limits)."""
    return 0.8 if (round(t / dt) // hold) % 2 else -0.8


@pytest.mark.parametrize("frames_behind", [1, 2])
@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_healthy_esc_behind_a_chattering_command_stays_healthy(frames_behind, min_timeout):
    """The status reflects the command of one or two cycles ago (transport, report period,
    scheduling): judged against the command history it can reflect, never the latest alone (CI:
    "rpm -337 does not follow the command (28..399 expected)" after the command changed sign)."""
    m, dt = HealthMonitor(8, LIM), 0.1
    t = 0.0
    while t <= 5.0:
        rpm_u = chatter(t - frames_behind * dt, frames_behind)  # what the ESC had when it reported
        st = [good(t, rpm_u)] * 8
        h = m.update(t, st, [chatter(t, frames_behind)] * 8, min_timeout)
        assert all(x.ok for x in h), (t, h[0])
        t += dt


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_stuck_thruster_fails_within_fault_time_plus_latency(min_timeout):
    """Stuck at its last command (-0.8) while the command reverses at t = 2 s: still caught,
    at most ``fault_time_s`` + the latency window (+ one cycle) after the command moved."""
    m, dt = HealthMonitor(8, LIM), 0.1
    latency = min(max(LIM.status_latency_s, min_timeout), max(LIM.status_timeout_s, min_timeout))
    t, failed_at = 0.0, None
    while t <= 5.0:
        u = -0.8 if t < 2.0 - 1e-9 else 0.8
        st = [good(t, -0.8)] + [good(t, u)] * 7
        h = m.update(t, st, [u] * 8, min_timeout)
        assert all(x.ok for x in h[1:])
        if failed_at is None and not h[0].ok:
            failed_at = t
            assert "rpm" in h[0].reason
        t += dt
    assert failed_at is not None
    assert 2.0 + LIM.fault_time_s - 1e-9 <= failed_at <= 2.0 + LIM.fault_time_s + latency + dt + 1e-9


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_rotor_stuck_inside_a_chattering_command_is_caught_by_its_frozen_rpm(min_timeout):
    """Stuck at -0.3 while the command swings between -0.6 and 0.0 around it (1 Hz): the band
    check never sees it (the band always holds -0.3), the flat rpm does, within W + fault_time."""
    m, dt = HealthMonitor(8, LIM), 0.1
    latency = min(max(LIM.status_latency_s, min_timeout), max(LIM.status_timeout_s, min_timeout))
    t, failed_at = 0.0, None
    while t <= 6.0:
        u = -0.3 + 0.3 * math.sin(2 * math.pi * t)
        rpm_u = -0.3 + 0.3 * math.sin(2 * math.pi * (t - 0.1))  # a healthy ESC, one frame behind
        st = [good(t, -0.3 if t >= 2.0 else rpm_u)] + [good(t, rpm_u)] * 7
        h = m.update(t, st, [u] * 8, min_timeout)
        assert all(x.ok for x in h[1:]), (t, h[1])
        if failed_at is None and not h[0].ok:
            failed_at = t
            assert "frozen" in h[0].reason, h[0].reason
        t += dt
    assert failed_at is not None
    assert failed_at <= 2.0 + latency + FROZEN_SPAN_S + LIM.fault_time_s + dt + 1e-9


def test_a_quick_rotor_after_a_step_is_not_frozen():
    """Step then hold: the command stops moving, the expected speed still drifts (slowest lag),
    a quick rotor is already flat: not frozen, whatever the status rate."""
    for period in (0.05, 0.1, 0.3):
        m = HealthMonitor(8, LIM)
        run(m, 0.0, 2.0, lambda t: good(t, -0.9), u=-0.9, dt=period)
        h, _ = run(m, 2.0 + period, 5.0, lambda t: good(t, 0.9), u=0.9, dt=period)
        assert all(x.ok for x in h) and h[0].since == -float("inf"), (period, h[0])


def test_a_rotor_standing_in_the_dead_band_under_a_chattering_command_is_not_frozen():
    """An ESC reports 0 rpm for commands inside its dead band (±7 % on a T200, wider on others):
    a command chattering there is no stuck rotor."""
    m = HealthMonitor(8, LIM)
    h, _ = run(m, 0.0, 1.0, lambda t: good(t, 0.0))
    t = 1.0
    while t <= 5.0:
        u = 0.15 if round(t / 0.1) // 3 % 2 else -0.15  # a ±15 % dead band, flipped every 0.3 s
        h = m.update(t, [good(t, 0.0)] * 8, [u] * 8)
        assert all(x.ok for x in h), (t, h[0])
        t += 0.1


def _bus(seed, n_polls, dead=None, stall_every=0, split_every=0, min_timeout=1.0):
    """Eight ESCs at 20 Hz on one in-order bus, read every 0.1 s (min_timeout 1 s: a sped-up clock).
    ``dead``: (thruster, t) it stops; ``stall_every``: the reader misses polls (one in
    ``stall_every``, at most two in a row: with a split drain, still within the 0.5 s timeout),
    then drains the backlog at once; ``split_every``: now and then a poll stops short of
    the newest round's ESCs 4-7 (they come with the next). Yields (t, statuses, failed)."""
    import random

    rng = random.Random(seed)
    m = HealthMonitor(8, LIM)
    seq = [0] * 8
    last = [None] * 8
    pending = []  # (emit t, esc) in bus order
    t_emit, skipped = 0.0, 0
    for k in range(n_polls):
        t = k * 0.1
        while t_emit <= t + 1e-9:
            for e in range(8):
                if dead is None or e != dead[0] or t_emit < dead[1]:
                    pending.append((t_emit, e))
            t_emit += 0.05
        if k and stall_every and skipped < 2 and rng.random() < 1.0 / stall_every:
            skipped += 1
            continue  # the reader did not run: the frames wait on the bus
        skipped = 0
        take = pending
        if k and split_every and rng.random() < 1.0 / split_every:
            newest = pending[-1][0] if pending else 0.0  # the last round's ESCs 4-7 come with the next poll
            cut = next((n for n, (te, e) in enumerate(pending) if te == newest and e >= 4), len(pending))
            take = pending[:cut]
        for _, e in take:
            seq[e] += 1
            last[e] = EscStatus(t=t, rpm=0, voltage=16.0, current=1.0, temperature_c=20.0, error_count=0, seq=seq[e])
        del pending[: len(take)]
        yield t, m.update(t, last, [0.0] * 8, min_timeout)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(5))
def test_a_reader_that_stalls_or_drains_part_of_the_bus_fails_no_esc(seed, min_timeout):
    """The siblings' statuses prove the reader runs only as far as it has read: a stalled reader
    (all quiet, then the backlog at once) and a partial drain (the next poll brings the rest) are
    no silent ESC, on the vehicle (1x) and on a sped-up clock whose floor no longer covers them."""
    for t, h in _bus(seed, 600, stall_every=5, split_every=4, min_timeout=min_timeout):
        assert all(x.ok for x in h), (t, h)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(3))
def test_a_dead_esc_among_reporting_siblings_fails_long_before_the_floor(seed, min_timeout):
    """Dead at 30 s, on the vehicle (its 0.5 s timeout) or sped up (min_timeout 1 s): silent
    once a quorum of siblings has SILENT_PERIODS newer statuses (two polls; partial drains delay
    it by one poll each), the others never."""
    failed_at = None
    for t, h in _bus(seed, 400, dead=(3, 30.0), split_every=4, min_timeout=min_timeout):
        assert all(x.ok for i, x in enumerate(h) if i != 3), (t, h)
        if failed_at is None and not h[3].ok:
            failed_at = t
            assert h[3].reason == "silent"
    assert failed_at is not None and 30.0 < failed_at <= 30.0 + 0.5 + 1e-9


def test_a_late_status_under_a_chattering_command_is_not_frozen():
    """Healthy ESCs one cycle behind the command; now and then a poll brings no status and the
    next brings it one cycle older still. The frozen window ends at the newest status, not now:
    no fault (with a window ending at now, a healthy surge pair was failed as "rpm frozen" in a
    full-stack flight: the commands of the cycle no status had reflected yet counted as swept)."""
    m, dt = HealthMonitor(8, LIM), 0.1
    last = [None] * 8
    for k in range(300):
        t = k * dt
        if k % 7 != 3:  # every 7th poll brings nothing
            late = 2 if k % 7 == 4 else 1  # ... and the next one a status one cycle older
            last = [good(t, chatter((k - late) * dt, 1))] * 8
        h = m.update(t, last, [chatter(t, 1)] * 8)
        assert all(x.ok for x in h), (t, h[0])


def test_a_frozen_rpm_is_judged_on_every_status_even_while_it_leaves_the_band():
    """Stuck at -0.2 while the command sits at 0.6 for three cycles, then dips to -0.2 for one: the
    band check fails, passes, fails; the frozen check sees every status (it is judged first) and
    the thruster fails within the frozen window and the fault time."""
    m, dt = HealthMonitor(8, LIM), 0.1
    failed_at = None
    for k in range(80):
        t = k * dt
        u = -0.2 if k % 4 == 3 else 0.6
        prev = -0.2 if (k - 1) % 4 == 3 else 0.6
        h = m.update(t, [good(t, -0.2 if t >= 2.0 else prev)] + [good(t, prev)] * 7, [u] * 8)
        assert all(x.ok for x in h[1:]), (t, h[1])
        if failed_at is None and not h[0].ok:
            failed_at = t
    assert failed_at is not None and failed_at <= 2.0 + LIM.status_latency_s + FROZEN_SPAN_S + LIM.fault_time_s + 0.2


class _Plant:
    """Eight rotors behind the commands: each follows the command in force at ``t − delay(t)``
    through its own first-order spin-up (``taus``, s, at most the accepted ``rpm_tau_s``);
    ``stuck``: (rotor, t) from which it keeps its speed. Statuses are stamped on receipt."""

    def __init__(self, taus, delay, stuck=None):
        self.taus, self.delay, self.stuck = taus, delay, stuck
        self.history = []  # (t, commands) sent
        self.u = [0.0] * 8
        self.t_plant = None

    def command(self, t, u):
        self.history.append((t, list(u)))

    def _in_force(self, tp):
        c = [0.0] * 8
        for t, u in self.history:
            if t > tp:
                break
            c = u
        return c

    def status(self, t):
        tp = t - self.delay(t)
        if self.t_plant is not None and tp > self.t_plant:
            c, dt = self._in_force(tp), tp - self.t_plant
            for e in range(8):
                if self.stuck is None or e != self.stuck[0] or t < self.stuck[1]:
                    self.u[e] += (c[e] - self.u[e]) * (1.0 - math.exp(-dt / self.taus[e]))
        self.t_plant = tp if self.t_plant is None else max(self.t_plant, tp)
        return [good(t, x) for x in self.u]


def _fly(plant, commands, t1, min_timeout, dt=0.1):
    """Every dt up to t1: read the statuses, judge them against the commands sent so far, send
    ``commands(t)`` (eight values), as the daemon's cycle does; yields (t, health)."""
    m = HealthMonitor(8, LIM)
    t, sent = 0.0, [0.0] * 8
    while t <= t1 + 1e-9:
        h = m.update(t, plant.status(t), sent, min_timeout)
        sent = commands(t)
        plant.command(t, sent)
        yield t, h
        t += dt


def _sweep(t):
    """Every rotor's command moves: a slow sweep plus an irregular chatter (a sliding-mode law),
    each its own."""
    k = round(t * 10)
    return [
        0.6 * math.sin(0.9 * t + e) + (0.2 if (math.sin(12.9898 * k + 78.233 * e) * 43758.5) % 1 > 0.5 else -0.2)
        for e in range(8)
    ]


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_stuck_rotor_fails_at_its_siblings_delay_not_the_floor(min_timeout):
    """Stuck at -0.8 (saturated) at t = 2 s, its command reverses at 2.5 s; the siblings follow
    one cycle late: "rpm lag" within 2 statuses + a cycle of the move, whatever the clock's floor
    (before: fault_time + L, 1.2 s at min_timeout 1 s)."""
    plant = _Plant([0.1] * 8, lambda t: 0.1, stuck=(0, 2.0))

    def commands(t):
        u = _sweep(t)
        u[0] = -0.8 if t < 2.5 - 1e-9 else 0.8
        return u

    failed_at = None
    for t, h in _fly(plant, commands, 5.0, min_timeout):
        assert all(x.ok for x in h[1:]), (t, h)
        if failed_at is None and not h[0].ok:
            failed_at, reason = t, h[0].reason
    assert failed_at is not None and failed_at <= 2.5 + 0.1 + 3 * 0.1 + 1e-9, failed_at
    assert reason.startswith("rpm"), reason


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("late_real", [0.1, 0.3])
def test_a_plant_running_late_fails_no_rotor(min_timeout, late_real):
    """From t = 3 s the plant runs at half speed until it is ``late_real`` s of real time behind
    the clock (×10 on a sped-up clock, min_timeout 1 s), then keeps up: every status still comes,
    only late. The siblings show the delay, so no rotor is judged on commands it had not received."""
    speedup = 10.0 if min_timeout else 1.0
    late = late_real * speedup

    def delay(t):
        return 0.1 + min(late, 0.5 * max(0.0, t - 3.0))

    plant = _Plant([0.05, 0.1, 0.2, 0.15, 0.1, 0.05, 0.2, 0.1], delay)
    for t, h in _fly(plant, _sweep, 3.0 + 2.0 * late + 6.0, min_timeout):
        assert all(x.ok for x in h), (t, h)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(3))
def test_healthy_rotors_with_jittering_delivery_are_never_judged_off(seed, min_timeout):
    """Each status reflects the command of 0-3 cycles ago at random (a loaded host), spin-ups
    between 0.02 s and rpm_tau_s, every command moving: no rotor fails."""
    import random

    rng = random.Random(seed)
    plant = _Plant([rng.uniform(0.02, LIM.rpm_tau_s) for _ in range(8)], lambda t: rng.choice((0.0, 0.1, 0.2, 0.3)))
    for t, h in _fly(plant, _sweep, 20.0, min_timeout):
        assert all(x.ok for x in h), (t, h)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_one_status_off_at_the_siblings_delay_is_no_failure(min_timeout):
    """One wild status (a glitch on the bus) is off at every delay, but the rpm lag check needs
    FOLLOW_STATUSES in a row; the next status follows again."""

    class Glitch(_Plant):
        def status(self, t):
            st = super().status(t)
            return [replace(st[0], rpm=-st[0].rpm - 3000)] + st[1:] if abs(t - 5.1) < 1e-9 else st

    for t, h in _fly(Glitch([0.1] * 8, lambda t: 0.1), _sweep, 8.0, min_timeout):
        assert all(x.ok for x in h), (t, h)


def test_fmin_reduce_is_nanmin_on_the_lag_checks_arrays():
    """The rpm lag check takes np.fmin/fmax.reduce for np.nanmin/nanmax (no warnings filter per
    cycle): the same values, also on rows with no history yet (all NaN) and on empty histories."""
    import warnings

    import numpy as np

    rng = np.random.default_rng(3)
    for _ in range(200):
        a = rng.uniform(0.0, 4000.0, size=(rng.integers(1, 9), 40))
        a[rng.random(a.shape) < 0.4] = np.nan
        a[rng.random(a.shape[0]) < 0.3] = np.nan  # whole rows without history
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            want_min, want_max = np.nanmin(a, axis=1), np.nanmax(a, axis=1)
            want_all = np.nanmin(a)
        np.testing.assert_array_equal(np.fmin.reduce(a, axis=1), want_min)
        np.testing.assert_array_equal(np.fmax.reduce(a, axis=1), want_max)
        np.testing.assert_array_equal(np.fmin.reduce(a, axis=None), want_all)


def test_the_rpm_lag_check_warns_nothing_before_any_history():
    """Without the warnings filter, the all-NaN rows of the first statuses raise no RuntimeWarning."""
    import warnings

    m = HealthMonitor(8, LIM)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        h, _ = run(m, 0.0, 3.0, lambda t: good(t, 0.5 * math.sin(t)), u=0.0)
    assert all(x.ok for x in h[1:])


def _probed(level_N: float, amplitude_N: float, hz: float = 2.5):
    """Commands (normalised, 8) of a steady demand of ``level_N`` on every thruster plus the
    null-space probe (autopilot.control.probe) of ``amplitude_N`` at ``hz``, through the curve."""
    from autopilot.control.allocation import cyclops_B
    from autopilot.control.probe import NullProbe
    from drivers.thrusters.curve import ThrustCurve

    curve = ThrustCurve(max_forward_N=50.0, max_reverse_N=50.0)
    probe = NullProbe(cyclops_B(0.58, math.radians(115.5)), amplitude_N, hz, 0.1)

    def commands(t):
        u = [level_N] * 8
        if probe.enabled:
            u = probe.apply(u, round(t * 10), 50.0, 50.0)[0].tolist()
        return [float(curve.command(x)) for x in u]

    return commands


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_rotor_stuck_under_a_steady_demand_is_caught_only_with_the_probe(min_timeout):
    """The demand stands (station keeping in calm water): a rotor stuck at 2 s delivers what it
    is commanded and nothing on the bus differs, so without excitation it is never caught. With
    the null-space probe every rotor's command swings, the siblings follow and show their
    delay, and the stuck one is caught ("rpm lag: frozen") once a half-period of the probe has
    held its command away from it for longer than the fast check's reach (the siblings' delay,
    a read and a report period: a status may show any command of that span): at 1 Hz within a
    probe period (1 s) plus the status lag, whatever the clock's floor. At 2.5 Hz each half
    (0.2 s) is shorter than the reach, and the other half explains the stuck rotor's speed.
    (Before the reach, the check judged on the siblings' delay alone and failed healthy rotors
    whose statuses skipped a one-cycle command: the soak's false failures.)"""
    for amplitude, hz, caught in ((0.0, 1.0, False), (5.0, 2.5, False), (10.0, 1.0, True)):
        # rotors at the slowest accepted spin-up: still moving a half-period after each flip (the
        # check judges only while the siblings move, which proves the plant runs)
        plant = _Plant([LIM.rpm_tau_s] * 8, lambda t: 0.1, stuck=(0, 2.0))
        failed_at = None
        for t, h in _fly(plant, _probed(20.0, amplitude, hz), 6.0, min_timeout):
            assert all(x.ok for x in h[1:]), (amplitude, t, h)
            if failed_at is None and not h[0].ok:
                failed_at, reason = t, h[0].reason
        if caught:
            assert failed_at is not None and failed_at <= 2.0 + 1.0 + 0.1 + 1e-9, failed_at
            assert reason.startswith("rpm lag"), reason
        else:
            assert failed_at is None, (failed_at, reason)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(3))
def test_healthy_rotors_under_the_probe_with_jittering_delivery_are_never_judged_off(seed, min_timeout):
    """The probe's square wave on every rotor, statuses of 0-3 cycles ago at random (a loaded
    host: stale statuses repeat the same rpm on all of them), spin-ups up to rpm_tau_s: no rotor
    is judged frozen."""
    import random

    rng = random.Random(seed)
    plant = _Plant([rng.uniform(0.02, LIM.rpm_tau_s) for _ in range(8)], lambda t: rng.choice((0.0, 0.1, 0.2, 0.3)))
    probed = _probed(10.0, 5.0)

    def commands(t):
        return [a + 0.5 * b for a, b in zip(probed(t), _sweep(t), strict=True)]

    for t, h in _fly(plant, commands, 20.0, min_timeout):
        assert all(x.ok for x in h), (t, h)


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("p_late", [0.1, 0.3, 0.5])
def test_statuses_that_skip_a_one_cycle_command_fail_no_rotor(p_late, seed, min_timeout):
    """The soak's false failures ("frozen at -332 while the command swept -332..461", 17 in 3 h at
    10x, thruster pairs lost, the vehicle surfaced): the vectored four chatter across the dead
    band, -332 rpm with a one-cycle blip to +461 now and then; each status shows the command of
    one cycle ago, or (``p_late``: a status emitted just before the command arrived) of two. A
    status then skips a blip, and three in a row may all read -332 while the commands swept to
    +461: every one of them is explained by a command it may show, so no rotor is frozen."""
    import random

    rng = random.Random(seed)
    plant = _Plant([0.01] * 8, lambda t: 0.15 if rng.random() < p_late else 0.05)

    def commands(t):
        u = _sweep(t)
        for e in (2, 3, 4, 5):
            u[e] = 461 / 3800 if rng.random() < 0.3 else -332 / 3800
        return u

    for t, h in _fly(plant, commands, 60.0, min_timeout):
        assert all(x.ok for x in h), (t, [x.reason for x in h if not x.ok])


class _Counted(_Plant):
    """A :class:`_Plant` whose statuses carry ``seq`` (the driver counts them), with rotor 0's
    status handed over by ``deliver(t, status)``: the same object again when none came."""

    def __init__(self, taus, delay, deliver):
        super().__init__(taus, delay)
        self.deliver, self.seq = deliver, 0

    def status(self, t):
        self.seq += 1
        return [replace(x, seq=self.seq) for x in super().status(t)]


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_status_the_reader_overwrote_during_a_command_spike_is_no_frozen_rpm(min_timeout):
    """A late reader found two statuses of rotor 0 at once and kept the newer (its seq steps by
    2): the one it lost showed a one-cycle command spike, the ones around it show the steady
    speed. Its statuses look flat while its commands swept: a status may skip a one-cycle command,
    so no failure (the fast frozen check before commit 7d56829 failed it as "rpm lag: frozen" at
    5.2 s; checked)."""
    base, spike = -0.09, 0.08

    def commands(t):
        u = _sweep(t)
        u[0] = spike if abs(t - 5.0) < 1e-9 else base
        return u

    last = {}

    class Plant(_Counted):
        def status(self, t):
            st = super().status(t)
            if abs(t - 5.1) < 1e-9:  # the status that shows the spike is lost: none new this cycle
                st[0] = last[0]
            last[0] = st[0]
            return st

    plant = Plant([0.02] + [0.05] * 7, lambda t: 0.1, None)
    seen = False
    for t, h in _fly(plant, commands, 7.0, min_timeout):
        assert all(x.ok for x in h), (t, h)
        seen |= t > 5.15 and plant.seq > 0
    assert seen


@pytest.mark.parametrize("min_timeout", [0.0, 1.0])
def test_a_rotor_whose_statuses_start_coming_late_is_no_frozen_rpm(min_timeout):
    """The siblings follow two cycles late. From 4.95 s rotor 0's statuses come 0.15 s later
    still (its frames wait on the bus): the one due at 5.1 s comes at 5.3 s, and up to 5.4 s they
    show the speed of before the step its command took at 5.1 s, which the siblings' delay says a
    status of 5.3 s must show. A status that came late shows older commands: no failure (a check
    that judged the newest status on the siblings' delay alone failed it as "rpm lag: frozen";
    checked on a run-based variant of the check)."""
    siblings = _Plant([0.05] * 8, lambda t: 0.2)
    rotor0 = _Plant([0.05] * 8, lambda t: 0.2 if t < 4.95 else 0.35)
    seq, last = [0], {}

    class Plant:
        def command(self, t, u):
            siblings.command(t, u)
            rotor0.command(t, u)

        def status(self, t):
            st = siblings.status(t)
            mine = rotor0.status(t)[0]
            seq[0] += 1
            st = [replace(x, seq=seq[0]) for x in st]
            if 5.05 < t < 5.25:
                st[0] = last[0]  # its frame is still on the bus
            else:
                # one status per period of its own, consecutive: the late one is not a lost one
                st[0] = replace(mine, seq=(last[0].seq + 1) if 0 in last else seq[0])
            last[0] = st[0]
            return st

    def commands(t):
        u = _sweep(t)
        u[0] = -0.09 if t < 5.1 - 1e-9 else 0.2
        return u

    for t, h in _fly(Plant(), commands, 7.0, min_timeout):
        assert all(x.ok for x in h), (t, h)
