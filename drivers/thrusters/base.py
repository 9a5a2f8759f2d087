"""The thruster interface the daemon relies on (modelled on python-can's ``BusABC``).

:class:`Thrusters` owns what every backend shares: typed options (:class:`ThrusterOptions`,
parsed by :func:`drivers.base.parse_options`, the one validator of driver options), the thrust
curves and the limits they imply (:meth:`Thrusters.limits`), status freshness, per-thruster
health (:mod:`drivers.thrusters.health`) and an idempotent :meth:`Thrusters.shutdown` that
commands zero thrust before the bus closes. A backend writes the wire side: :meth:`open`,
:meth:`command`, :meth:`zero`, :meth:`poll`, :meth:`status`, :attr:`is_open`, :attr:`bus_ok`
and :meth:`_close`, and calls :meth:`_sent` with the normalised commands it put on the wire.
"""

from __future__ import annotations

import time
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from drivers.base import parse_options
from drivers.errors import DriverConfigError
from drivers.thrusters.curve import ThrustCurve
from drivers.thrusters.health import HealthLimits, HealthMonitor, ThrusterHealth

__all__ = ["N_THRUSTERS", "EscStatus", "ThrustLimits", "ThrusterHealth", "ThrusterOptions", "Thrusters", "parse_curves"]

N_THRUSTERS = 8


@dataclass(frozen=True, slots=True)
class EscStatus:
    """Latest ``esc.Status`` of one thruster's ESC, in SI units.

    Attributes
    ----------
    t : float
        Receive time on the driver's clock, s.
    rpm : int
        Signed shaft speed, rev/min.
    voltage : float
        Supply voltage, V.
    current : float
        Current, A.
    temperature_c : float
        Temperature, °C (the wire carries K).
    error_count : int
        The ESC's cumulative error count.
    power_rating_pct : int
        Instant demand, % of maximum.
    esc_index : int
        ESC index the status came from.
    source_node_id : int
        DroneCAN node id of the ESC.
    seq : int
        Statuses received from this ESC since the bus opened, this one included (0: not counted);
        health compares it with its siblings' (a silent ESC among reporting ones).
    """

    t: float
    rpm: int
    voltage: float
    current: float
    temperature_c: float
    error_count: int
    power_rating_pct: int = 0
    esc_index: int = -1
    source_node_id: int = 0
    seq: int = 0


@dataclass(frozen=True, slots=True)
class ThrustLimits:
    """Per-thruster thrust range from the curves: ``-reverse_N[i] <= u_i <= forward_N[i]`` (N)."""

    forward_N: tuple[float, ...]
    reverse_N: tuple[float, ...]


def parse_curves(value: Any) -> tuple[ThrustCurve, ...]:
    """Thrust curves from an option value: None (T200-like), one mapping or curve, or 8 of them."""
    try:
        if value is None:
            return (ThrustCurve(),) * N_THRUSTERS
        if isinstance(value, ThrustCurve):
            return (value,) * N_THRUSTERS
        if isinstance(value, Mapping):
            return (ThrustCurve.from_options(value),) * N_THRUSTERS
        if isinstance(value, Sequence) and not isinstance(value, str) and len(value) == N_THRUSTERS:
            return tuple(v if isinstance(v, ThrustCurve) else ThrustCurve.from_options(v) for v in value)
    except (DriverConfigError, TypeError) as exc:
        raise DriverConfigError(f"option 'curves': {exc}") from exc
    raise DriverConfigError(
        f"option 'curves' must be one mapping of ThrustCurve fields or a list of {N_THRUSTERS}, got {value!r}"
    )


def _positive(name: str, value: float, lo: float, hi: float) -> None:
    if not lo <= value <= hi:
        raise DriverConfigError(f"option {name!r} must be in [{lo}, {hi}], got {value!r}")


@dataclass(frozen=True, slots=True)
class ThrusterOptions:
    """Options every thruster driver accepts.

    Attributes
    ----------
    curves : mapping or sequence of 8 mappings, default T200-like
        :class:`ThrustCurve` fields, one shared mapping or one per thruster (a tuple of
        :class:`ThrustCurve` after parsing).
    status_timeout_s : float
        Age after which an ESC's status is no longer fresh (the thruster is then silent), s.
    max_rpm : float
        Shaft speed at command ±1, rev/min; 0 disables the rpm-follows-command check.
    rpm_tau_s : float
        Spin-up time constant assumed for the expected rpm, s.
    rpm_tolerance : float
        Largest accepted |rpm − expected| as a fraction of ``max_rpm``.
    max_current_A : float
        Over-current threshold, A.
    max_temperature_c : float
        Over-temperature threshold, °C.
    max_error_rate : float
        Largest accepted growth of the ESC's error count, 1/s (over the last second).
    fault_time_s : float
        How long a thruster must be bad before it is failed, s.
    rejoin_time_s : float
        How long a failed thruster must be good before it rejoins, s.
    status_latency_s : float
        Longest delay between a command and the status that reflects it (transport, the ESC's
        report period, scheduling), s: the rpm is judged against the commands of that window.
    """

    curves: Any = None
    status_timeout_s: float = 0.3
    max_rpm: float = 3800.0
    rpm_tau_s: float = 0.2
    rpm_tolerance: float = 0.35
    max_current_A: float = 40.0
    max_temperature_c: float = 90.0
    max_error_rate: float = 5.0
    fault_time_s: float = 0.2
    rejoin_time_s: float = 3.0
    status_latency_s: float = 0.2

    def __post_init__(self) -> None:
        object.__setattr__(self, "curves", parse_curves(self.curves))
        _positive("status_timeout_s", self.status_timeout_s, 1e-3, 60.0)
        _positive("max_rpm", self.max_rpm, 0.0, 1e6)
        _positive("rpm_tau_s", self.rpm_tau_s, 0.0, 10.0)
        _positive("rpm_tolerance", self.rpm_tolerance, 0.01, 10.0)
        _positive("max_current_A", self.max_current_A, 0.1, 1e4)
        _positive("max_temperature_c", self.max_temperature_c, -50.0, 500.0)
        _positive("max_error_rate", self.max_error_rate, 0.0, 1e6)
        _positive("fault_time_s", self.fault_time_s, 0.0, 60.0)
        _positive("rejoin_time_s", self.rejoin_time_s, 0.0, 3600.0)
        _positive("status_latency_s", self.status_latency_s, 0.0, 60.0)

    def health_limits(self) -> HealthLimits:
        return HealthLimits(**{f.name: getattr(self, f.name) for f in fields(HealthLimits)})


class Thrusters(ABC):
    """Eight thrusters behind one bus.

    Parameters
    ----------
    name : str
        Instance name, for logs and errors.
    options : mapping, optional
        See the backend's ``Options`` (a :class:`ThrusterOptions` subclass); an unknown key or a
        bad value is a :class:`~drivers.errors.DriverConfigError` naming it.
    clock : callable, optional
        Monotonic time source, s; :func:`time.monotonic` by default.

    Notes
    -----
    :meth:`command`, :meth:`zero` and :meth:`poll` never raise bus errors (they are counted and
    shown by :attr:`bus_ok`): the daemon calls them every cycle. :meth:`shutdown` commands zero
    thrust, then closes the bus; calling it twice is safe.
    """

    kind: ClassVar[str] = "thrusters"
    Options: ClassVar[type[ThrusterOptions]] = ThrusterOptions
    n_thrusters: ClassVar[int] = N_THRUSTERS

    def __init__(
        self, name: str, options: Mapping[str, Any] | None = None, clock: Callable[[], float] | None = None
    ) -> None:
        self.name = name
        try:
            self.options = parse_options(self.Options, options)
        except DriverConfigError as exc:
            raise DriverConfigError(f"{name}: {exc}") from exc
        self._clock = clock or time.monotonic
        self.curves: tuple[ThrustCurve, ...] = self.options.curves
        self._last_u: tuple[float, ...] = (0.0,) * N_THRUSTERS
        self._monitor = HealthMonitor(N_THRUSTERS, self.options.health_limits())
        self._health: tuple[ThrusterHealth, ...] = (ThrusterHealth(),) * N_THRUSTERS

    # ------------------------------------------------------------------ backend side
    @abstractmethod
    def open(self) -> None:
        """Open the bus (idempotent); raise :class:`~drivers.errors.TransportError` on failure."""

    @property
    @abstractmethod
    def is_open(self) -> bool:
        """True between :meth:`open` and :meth:`shutdown`."""

    @property
    @abstractmethod
    def bus_ok(self) -> bool:
        """False after a bus error, until the next successful transfer."""

    @abstractmethod
    def command(self, thrusts_N: Sequence[float]) -> None:
        """Command eight thrusts, N (NaN/inf sent as zero, out-of-range values clamped to the
        curve); raises ValueError for not exactly eight values, never a bus error."""

    @abstractmethod
    def zero(self) -> None:
        """Command zero thrust on every thruster."""

    @abstractmethod
    def poll(self) -> int:
        """Drain received status without blocking; return the number of statuses decoded."""

    @abstractmethod
    def status(self) -> tuple[EscStatus | None, ...]:
        """Latest status per thruster 0..7 (None until its first one)."""

    @abstractmethod
    def _close(self) -> None:
        """Close the bus (called once by :meth:`shutdown`, after zero thrust)."""

    def _sent(self, commands: Sequence[float]) -> None:
        """Record the normalised commands (in [-1, 1]) a transfer carried (for health)."""
        self._last_u = tuple(float(c) for c in commands)

    # ------------------------------------------------------------------ shared
    def limits(self) -> ThrustLimits:
        """Per-thruster forward and reverse thrust limits from the curves, N."""
        return ThrustLimits(tuple(c.max_forward_N for c in self.curves), tuple(c.max_reverse_N for c in self.curves))

    def last_commands(self) -> tuple[float, ...]:
        """Normalised commands of the last transfer sent, in [-1, 1]."""
        return self._last_u

    def fresh(self, now: float | None = None, min_timeout: float = 0.0) -> tuple[bool, ...]:
        """Per thruster: a status younger than ``max(status_timeout_s, min_timeout)`` at ``now``."""
        now = self._clock() if now is None else now
        timeout = max(self.options.status_timeout_s, min_timeout)
        return tuple(s is not None and now - s.t <= timeout for s in self.status())

    def reported_thrusts(self, now: float | None = None, min_timeout: float = 0.0) -> tuple[float, ...]:
        """Thrust each thruster delivers by its own ESC's report, N: the curve's thrust at the
        reported rpm as a command (``rpm / max_rpm``); 0 without a fresh status or without rpm
        (``max_rpm = 0``). What a failed thruster that still turns (stuck) pushes."""
        mx = self.options.max_rpm
        fresh = self.fresh(now, min_timeout)
        out = []
        for c, s, ok in zip(self.curves, self.status(), fresh, strict=True):
            u = max(-1.0, min(1.0, s.rpm / mx)) if ok and s is not None and mx > 0 else 0.0
            out.append(float(c.thrust(u)))
        return tuple(out)

    def update_health(self, now: float | None = None, min_timeout: float = 0.0) -> tuple[ThrusterHealth, ...]:
        """Judge every thruster now (call once per control cycle, after :meth:`poll`)."""
        now = self._clock() if now is None else now
        self._health = self._monitor.update(now, self.status(), self._last_u, min_timeout)
        return self._health

    def health(self) -> tuple[ThrusterHealth, ...]:
        """Health per thruster as of the last :meth:`update_health`."""
        return self._health

    def shutdown(self) -> None:
        """Command zero thrust, then close the bus. Safe to call twice; never raises bus errors."""
        if not self.is_open:
            return
        try:
            self.zero()
        finally:
            self._close()

    def __enter__(self) -> Thrusters:
        self.open()
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()
