"""Pressure to depth: pure functions, plus a start-up surface-pressure estimator.

Depth ``z`` is positive down, m (the body/NED convention of :mod:`drivers.samples`).

* :func:`depth_hydrostatic`: z = (p − p_surface)/(ρ g), constant density.
* :func:`depth_unesco`: UNESCO 1983 (Fofonoff & Millard, UNESCO technical paper 44; the
  Saunders–Fofonoff formula) from gauge pressure and latitude, which accounts for the
  compressibility of sea water and the variation of gravity with latitude and depth. Check
  value: 10000 dbar at 30° → 9712.653 m.
"""

from __future__ import annotations

import math

from drivers.errors import DriverConfigError

__all__ = [
    "G_STANDARD",
    "P_ATMOSPHERE",
    "RHO_FRESH",
    "RHO_SEA",
    "SurfaceZero",
    "depth_hydrostatic",
    "depth_unesco",
]

G_STANDARD = 9.80665  # m/s², standard gravity
P_ATMOSPHERE = 101325.0  # Pa, standard atmosphere
RHO_SEA = 1025.0  # kg/m³, typical sea water
RHO_FRESH = 997.0  # kg/m³, fresh water at 25 °C
DBAR = 1e4  # Pa


def depth_hydrostatic(
    pressure: float, p_surface: float = P_ATMOSPHERE, rho: float = RHO_SEA, g: float = G_STANDARD
) -> float:
    """Depth from absolute pressure with a constant density.

    .. math:: z = \\frac{p - p_{surface}}{\\rho g}

    Parameters
    ----------
    pressure : float
        Absolute pressure, Pa.
    p_surface : float
        Absolute pressure at the surface, Pa (see :class:`SurfaceZero`).
    rho : float
        Water density, kg/m³.
    g : float
        Gravity, m/s².

    Returns
    -------
    float
        Depth, m, positive down (negative above the zero level).
    """
    if not (rho > 0 and g > 0):
        raise DriverConfigError(f"rho and g must be > 0, got rho={rho!r} kg/m³, g={g!r} m/s²")
    return (pressure - p_surface) / (rho * g)


def depth_unesco(pressure: float, latitude: float, p_surface: float = P_ATMOSPHERE) -> float:
    """UNESCO 1983 depth from absolute pressure and latitude (Fofonoff & Millard 1983).

    With :math:`p` the gauge pressure in dbar and :math:`x = \\sin^2(\\varphi)`:

    .. math::
        g = 9.780318\\,(1 + (5.2788\\times10^{-3} + 2.36\\times10^{-5} x)\\,x)
            + 1.092\\times10^{-6} p

        z = \\frac{(((-1.82\\times10^{-15} p + 2.279\\times10^{-10}) p - 2.2512\\times10^{-5})
            p + 9.72659)\\, p}{g}

    Parameters
    ----------
    pressure : float
        Absolute pressure, Pa.
    latitude : float
        Latitude, degrees.
    p_surface : float
        Absolute pressure at the surface, Pa.

    Returns
    -------
    float
        Depth, m, positive down (for sea water of salinity 35, 0 °C, as the formula assumes).
    """
    p = (pressure - p_surface) / DBAR
    x = math.sin(math.radians(latitude)) ** 2
    g = 9.780318 * (1.0 + (5.2788e-3 + 2.36e-5 * x) * x) + 1.092e-6 * p
    return (((-1.82e-15 * p + 2.279e-10) * p - 2.2512e-5) * p + 9.72659) * p / g


class SurfaceZero:
    """Surface pressure as the mean of the first ``n`` valid samples at start-up.

    Parameters
    ----------
    n : int
        Samples to average.
    min_pressure, max_pressure : float
        Plausible surface pressure range, Pa; samples outside it are ignored (a sensor read
        while already submerged, or a glitch).

    Examples
    --------
    >>> zero = SurfaceZero(n=2)
    >>> zero.add(101000.0), zero.add(101200.0), zero.p_surface
    (False, True, 101100.0)
    """

    def __init__(self, n: int = 20, min_pressure: float = 80_000.0, max_pressure: float = 120_000.0):
        if n < 1:
            raise DriverConfigError(f"n must be >= 1, got {n!r}")
        self.n = n
        self.min_pressure = min_pressure
        self.max_pressure = max_pressure
        self._sum = 0.0
        self._count = 0
        self.rejected = 0

    @property
    def ready(self) -> bool:
        """True once ``n`` samples were averaged."""
        return self._count >= self.n

    @property
    def p_surface(self) -> float | None:
        """The surface pressure, Pa, or None until ready."""
        return self._sum / self._count if self.ready else None

    def add(self, pressure: float, valid: bool = True) -> bool:
        """Add one pressure, Pa (ignored once ready, when invalid or implausible).

        Returns
        -------
        bool
            :attr:`ready`.
        """
        if self.ready:
            return True
        if not valid or not math.isfinite(pressure) or not self.min_pressure <= pressure <= self.max_pressure:
            self.rejected += 1
            return False
        self._sum += pressure
        self._count += 1
        return self.ready

    def add_sample(self, sample) -> bool:
        """Add a :class:`~drivers.samples.PressureSample`; returns :attr:`ready`."""
        return self.add(sample.pressure, sample.valid)

    def reset(self) -> None:
        """Start averaging again (e.g. when surfaced)."""
        self._sum = 0.0
        self._count = 0
        self.rejected = 0
