"""Timestamped samples that drivers hand to the autopilot.

Times ``t`` are seconds on the *receiving* clock (the clock the driver was given), taken when the
frame's last byte was parsed. SI units throughout; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass

NOT_REPORTED = float("nan")  # one object: samples without a reported value compare equal


@dataclass(frozen=True, slots=True)
class VelocitySample:
    """DVL bottom-track velocity in the vehicle body frame (x forward, y starboard, z down), m/s."""

    t: float
    vx: float
    vy: float
    vz: float
    valid: bool
    altitude: float = float("nan")  # m above the bottom, nan when unknown
    fom: float = float("nan")  # figure of merit, m/s
    status: int = 0  # product status word (0 = no warning); see the driver
    # s, measurement → receipt: the DVL's own latency plus how much later than its promptest recent
    # report this one was read (drivers.clockmap); nan: not reported
    latency: float = NOT_REPORTED


def transmission_latency(time_of_validity: object, time_of_transmission: object) -> float:
    """s from a report's time_of_validity to its time_of_transmission (Water Linked, µs of the
    DVL's own clock; only the difference is used); nan when either is missing or zero or the
    difference is outside [0, 2] s (a clock fault, not a latency)."""
    tv, tt = time_of_validity, time_of_transmission
    if isinstance(tv, bool) or isinstance(tt, bool):
        return NOT_REPORTED
    if not isinstance(tv, int | float) or not isinstance(tt, int | float):
        return NOT_REPORTED
    if not (tv > 0 and tt > 0):  # nan fails too
        return NOT_REPORTED
    dt = (tt - tv) * 1e-6
    return dt if 0.0 <= dt <= 2.0 else NOT_REPORTED


@dataclass(frozen=True, slots=True)
class PositionSample:
    """DVL dead-reckoned position in its local frame (x north/forward, y east, z down), m."""

    t: float
    x: float
    y: float
    z: float
    valid: bool
    std: float = float("nan")  # m
    yaw: float = float("nan")  # rad
    roll: float = float("nan")  # rad
    pitch: float = float("nan")  # rad
    status: int = 0  # product status word (0 = ok); see the driver


@dataclass(frozen=True, slots=True)
class GyroSample:
    """Fibre-optic gyro output about the vehicle's z (down) axis.

    ``yaw_rate`` in rad/s (positive turning to starboard); ``heading`` in rad in [0, 2π) when the
    product gives one, else nan; ``delta_angle`` in rad since the previous sample when the gyro is
    in delta-angle mode, else nan.
    """

    t: float
    yaw_rate: float
    heading: float = float("nan")
    delta_angle: float = float("nan")
    valid: bool = True
    seq: int = -1
    temperature: float = float("nan")  # sensor temperature, °C


@dataclass(frozen=True, slots=True)
class PressureSample:
    """Absolute pressure (Pa) and temperature (°C) from a depth sensor."""

    t: float
    pressure: float
    temperature: float = float("nan")
    valid: bool = True
    status: int = 0  # product status byte (0 = ok); see the driver
