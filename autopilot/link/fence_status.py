"""The geofence bits of SYS_STATUS (``onboard_control_sensors_present/enabled/health``).

Ground stations read MAV_SYS_STATUS_GEOFENCE as PX4 and ArduPilot set it:
present and enabled while a fence is on (``GF_MAX_HOR_DIST`` or
``GF_MAX_VER_DIST`` > 0), healthy while the vehicle is inside it. A bit left
out reads as a breach to MAVProxy's fence module ("fence breach" at connect),
so the three are set together, from the same rule as the geofence failsafe
(``autopilot.safety.failsafe``): horizontal distance from home over
``GF_MAX_HOR_DIST`` [m] or altitude above home over ``GF_MAX_VER_DIST`` [m].
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["GEOFENCE", "geofence_bits"]

GEOFENCE = 0x100000  # MAV_SYS_STATUS_GEOFENCE


def geofence_bits(state: np.ndarray | None, hor_m: float, ver_m: float) -> tuple[int, int, int]:
    """(present, enabled, health) bits for the estimate ``state`` (NED about home [m],
    first three entries; None: no estimate yet, taken as inside)."""
    if not (hor_m > 0 or ver_m > 0):
        return 0, 0, 0
    inside = True
    if state is not None:
        north, east, down = (float(v) for v in state[:3])
        outside = (hor_m > 0 and math.hypot(north, east) > hor_m) or (ver_m > 0 and -down > ver_m)
        inside = not outside
    return GEOFENCE, GEOFENCE, GEOFENCE if inside else 0
