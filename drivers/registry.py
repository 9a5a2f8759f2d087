"""Driver registry: (kind, name) → ``"module:Class"``, imported only when asked for.

Modelled on python-can's ``BACKENDS`` table. Third-party packages can add drivers through the
entry-point group ``auv_autopilot.drivers``, with entry names ``"<kind>.<name>"``, e.g.::

    [project.entry-points."auv_autopilot.drivers"]
    "dvl.nortek_nucleus" = "nortek_auv.dvl:NucleusDvl"

Built-in names win over entry points of the same name.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from importlib.metadata import entry_points
from typing import Any

from drivers.errors import UnknownDriverError

__all__ = ["BACKENDS", "ENTRY_POINT_GROUP", "KINDS", "create", "known", "load"]

ENTRY_POINT_GROUP = "auv_autopilot.drivers"

BACKENDS: dict[tuple[str, str], str] = {
    ("dvl", "waterlinked_json"): "drivers.dvl.waterlinked_json:WaterLinkedJsonDvl",
    ("dvl", "waterlinked_serial"): "drivers.dvl.waterlinked_serial:WaterLinkedSerialDvl",
    ("dvl", "pd6"): "drivers.dvl.pd6:Pd6Dvl",
    ("gyro", "kvh_dsp1760"): "drivers.gyro.kvh_dsp1760:KvhDsp1760",
    ("gyro", "nmea_hdt"): "drivers.gyro.nmea_hdt:NmeaHdtGyro",
    ("pressure", "keller"): "drivers.pressure.keller:KellerSeries30",
    ("thrusters", "dronecan"): "drivers.thrusters.dronecan:DroneCanThrusters",
}
"""Built-in drivers. The ``thrusters`` kind is owned by :mod:`drivers.thrusters`."""

KINDS = ("dvl", "gyro", "pressure", "thrusters")


def _entry_point_backends() -> dict[tuple[str, str], str]:
    found: dict[tuple[str, str], str] = {}
    try:
        eps = entry_points(group=ENTRY_POINT_GROUP)
    except Exception:  # a broken installed distribution must not break the built-ins
        return found
    for ep in eps:
        kind, sep, name = ep.name.partition(".")
        if sep and name:
            found[(kind, name)] = ep.value
    return found


def _table() -> dict[tuple[str, str], str]:
    table = _entry_point_backends()
    table.update(BACKENDS)
    return table


def known(kind: str | None = None) -> list[str]:
    """Registered names of one kind (sorted), or ``"kind.name"`` of every driver."""
    table = _table()
    if kind is None:
        return sorted(f"{k}.{n}" for k, n in table)
    return sorted(n for k, n in table if k == kind)


def load(kind: str, name: str) -> type:
    """Import and return the driver class registered as (``kind``, ``name``).

    Raises
    ------
    UnknownDriverError
        Nothing is registered under that kind and name (the message lists the known names),
        or the registered module or class cannot be imported.
    """
    table = _table()
    target = table.get((kind, name))
    if target is None:
        kinds = sorted({k for k, _ in table})
        if kind not in kinds:
            raise UnknownDriverError(f"unknown driver kind {kind!r}; known kinds: {kinds}")
        raise UnknownDriverError(f"unknown {kind} driver {name!r}; known {kind} drivers: {known(kind)}")
    module_name, _, class_name = target.partition(":")
    try:
        module = importlib.import_module(module_name)
        return getattr(module, class_name)
    except (ImportError, AttributeError) as exc:
        raise UnknownDriverError(f"{kind} driver {name!r} is registered as {target!r} but: {exc}") from exc


def create(
    kind: str, name: str, options: Mapping[str, Any] | None = None, clock: Callable[[], float] | None = None
) -> Any:
    """Build the driver registered as (``kind``, ``name``) with ``options`` and ``clock``.

    Parameters
    ----------
    kind : str
        ``"dvl"``, ``"gyro"``, ``"pressure"`` or ``"thrusters"``.
    name : str
        Backend name, e.g. ``"waterlinked_json"``.
    options : mapping, optional
        Driver options (see the driver's ``Options`` dataclass).
    clock : callable, optional
        Time source, s (``time.monotonic`` by default).

    Raises
    ------
    UnknownDriverError
        Unknown kind or name.
    DriverConfigError
        Unknown option key (named in the message) or bad value.
    """
    cls = load(kind, name)
    return cls(name, dict(options or {}), clock)
