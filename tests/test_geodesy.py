"""NED -> geodetic (the closed form every telemetry and HIL_GPS step uses) against pymap3d."""

from __future__ import annotations

import numpy as np
import pymap3d
from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract.geodesy import geodetic_to_ned, ned_to_geodetic
from mavcontract.presets import Home

homes = st.builds(Home, st.floats(-89.9, 89.9), st.floats(-180.0, 180.0), st.floats(-500.0, 9000.0))
offsets = st.lists(st.floats(-1e5, 1e5), min_size=3, max_size=3).map(np.array)


@settings(max_examples=500, deadline=None)
@given(homes, offsets)
def test_ned_to_geodetic_matches_pymap3d(home: Home, ned: np.ndarray) -> None:
    lat, lon, alt = ned_to_geodetic(ned, home)
    ref = [float(v) for v in pymap3d.ned2geodetic(*ned, home.lat_deg, home.lon_deg, home.alt_m)]
    assert abs(lat - ref[0]) < 1e-9
    assert abs((lon - ref[1] + 180.0) % 360.0 - 180.0) < 1e-9
    assert abs(alt - ref[2]) < 1e-4  # 0.1 mm


@settings(max_examples=200, deadline=None)
@given(homes, offsets)
def test_round_trip_through_geodetic(home: Home, ned: np.ndarray) -> None:
    back = geodetic_to_ned(*ned_to_geodetic(ned, home), home)
    assert np.allclose(back, ned, atol=1e-4, rtol=0.0)
