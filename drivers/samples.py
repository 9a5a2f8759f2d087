"""Timestamped samples that drivers hand to the autopilot.

Times ``t`` are seconds on the *receiving* clock (the clock the driver was given), taken when the
frame's last byte was parsed. SI units throughout; angles in radians.
"""

from __future__ import annotations

from dataclasses import dataclass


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
