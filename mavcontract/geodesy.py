"""Geodesy about the home point: local NED [m] <-> geodetic (deg, deg, m AMSL).

Every process converts with these functions, so a position means the same on
both sides of every link. The maths is pymap3d's (WGS-84), not ours, with one
exception: NED -> geodetic runs every telemetry and HIL_GPS step, where
pymap3d's ECEF -> geodetic (array code, ~0.1-0.3 ms a call on scalars) would
cost more than the whole control step. There the NED offset is rotated into
ECEF about home's ECEF point (pymap3d's, cached per home) and ECEF ->
geodetic is Heikkinen's exact closed form (1982; as in Zhu, IEEE TAES 30(3),
1994), a few microseconds; a Hypothesis test holds it to pymap3d's result
within 1e-9 deg and 0.1 mm. Home is :class:`mavcontract.presets.Home`
(default PX4 SITL's: 47.397742 N, 8.545594 E, 488 m AMSL).
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pymap3d

from mavcontract.presets import Home

__all__ = ["Home", "geodetic_to_ned", "ned_to_geodetic", "pressure_hpa"]


_A = 6378137.0  # WGS-84 semi-major axis [m]
_B = 6356752.31424518  # semi-minor axis [m] (pymap3d's WGS-84)
_E2 = 1.0 - (_B / _A) ** 2  # first eccentricity squared
_EP2 = (_A / _B) ** 2 - 1.0  # second eccentricity squared


@functools.lru_cache(maxsize=16)
def _home_frame(home: Home) -> tuple[float, ...]:
    """Home's ECEF point [m] and the sines and cosines of its latitude and longitude."""
    x0, y0, z0 = (float(c) for c in pymap3d.geodetic2ecef(home.lat_deg, home.lon_deg, home.alt_m))
    lat, lon = math.radians(home.lat_deg), math.radians(home.lon_deg)
    return x0, y0, z0, math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)


def _ecef_to_geodetic(x: float, y: float, z: float) -> tuple[float, float, float]:
    """Heikkinen's closed form: (lat deg, lon deg, height above the ellipsoid m)."""
    p2 = x * x + y * y
    p = math.sqrt(p2)
    z2 = z * z
    f = 54.0 * _B * _B * z2
    g = p2 + (1.0 - _E2) * z2 - _E2 * (_A * _A - _B * _B)
    c = _E2 * _E2 * f * p2 / (g * g * g)
    s = (1.0 + c + math.sqrt(c * c + 2.0 * c)) ** (1.0 / 3.0)
    k = s + 1.0 + 1.0 / s
    pk = f / (3.0 * k * k * g * g)
    q = math.sqrt(1.0 + 2.0 * _E2 * _E2 * pk)
    r0 = -(pk * _E2 * p) / (1.0 + q) + math.sqrt(
        max(0.5 * _A * _A * (1.0 + 1.0 / q) - pk * (1.0 - _E2) * z2 / (q * (1.0 + q))
            - 0.5 * pk * p2, 0.0)
    )  # fmt: skip
    t = (p - _E2 * r0) ** 2
    u = math.sqrt(t + z2)
    v = math.sqrt(t + (1.0 - _E2) * z2)
    z0 = _B * _B * z / (_A * v)
    h = u * (1.0 - _B * _B / (_A * v))
    return math.degrees(math.atan2(z + _EP2 * z0, p)), math.degrees(math.atan2(y, x)), h


def ned_to_geodetic(ned: np.ndarray, home: Home) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) of a NED point [m] relative to home."""
    x0, y0, z0, sl, cl, so, co = _home_frame(home)
    n, e, d = float(ned[0]), float(ned[1]), float(ned[2])
    x = x0 - sl * co * n - so * e - cl * co * d
    y = y0 - sl * so * n + co * e - cl * so * d
    z = z0 + cl * n - sl * d
    return _ecef_to_geodetic(x, y, z)


def geodetic_to_ned(lat: float, lon: float, alt: float, home: Home) -> np.ndarray:
    """NED [m] (3,) relative to home of a geodetic point (deg, deg, m AMSL)."""
    n, e, d = pymap3d.geodetic2ned(lat, lon, alt, home.lat_deg, home.lon_deg, home.alt_m)
    return np.array([n, e, d], dtype=float)


def pressure_hpa(alt_m: float) -> float:
    """ISA static pressure [hPa] at altitude [m AMSL] (troposphere)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588
