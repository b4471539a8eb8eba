"""Geodesy about the home point: local NED [m] <-> geodetic (deg, deg, m AMSL).

Every process converts with these functions, so a position means the same on
both sides of every link. The maths is pymap3d's (WGS-84), not ours. Home is
:class:`mavcontract.presets.Home` (default PX4 SITL's: 47.397742 N,
8.545594 E, 488 m AMSL).
"""

from __future__ import annotations

import numpy as np
import pymap3d

from mavcontract.presets import Home

__all__ = ["Home", "geodetic_to_ned", "ned_to_geodetic", "pressure_hpa"]


def ned_to_geodetic(ned: np.ndarray, home: Home) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) of a NED point [m] relative to home."""
    lat, lon, alt = pymap3d.ned2geodetic(
        float(ned[0]), float(ned[1]), float(ned[2]), home.lat_deg, home.lon_deg, home.alt_m
    )
    return float(lat), float(lon), float(alt)


def geodetic_to_ned(lat: float, lon: float, alt: float, home: Home) -> np.ndarray:
    """NED [m] (3,) relative to home of a geodetic point (deg, deg, m AMSL)."""
    n, e, d = pymap3d.geodetic2ned(lat, lon, alt, home.lat_deg, home.lon_deg, home.alt_m)
    return np.array([n, e, d], dtype=float)


def pressure_hpa(alt_m: float) -> float:
    """ISA static pressure [hPa] at altitude [m AMSL] (troposphere)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588
