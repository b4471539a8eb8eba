"""GPS_RAW_INT: the vehicle's last GPS fix as its receiver gave it, with its accuracy.

As PX4 sends it, GPS_RAW_INT is the raw receiver output, not the estimate:
time_usec of the fix, lat/lon [degE7], alt [mm AMSL], eph/epv, vel [cm/s]
and satellites as the last HIL_GPS carried them, cog [cdeg] the direction
of its NED velocity. The MAVLink 2 extensions are filled from the simulated
receiver's noise settings (the sensor preset the vehicle and the EKF share,
``--noise``: 1 sigma figures):

- ``h_acc`` [mm] = horizontal position sigma, ``v_acc`` [mm] = vertical one,
  ``vel_acc`` [mm/s] = velocity sigma;
- ``hdg_acc`` [degE5]: the uncertainty of the track (cog) that velocity
  noise gives at the fix's ground speed ``vel``, atan2(vel sigma, speed): 90 deg at
  rest, ~1 deg at 5 m/s;
- ``alt_ellipsoid`` [mm] = alt: the simulated world has no geoid
  undulation (its altitudes are heights over the WGS84 ellipsoid, as
  :mod:`mavcontract.geodesy` computes them), as PX4's simulated GPS reports;
- ``yaw`` 0: the receiver gives no heading (the MAVLink "not provided").

``fix_type`` is the autopilot's view of the receiver now: the last fix's
type, or GPS_FIX_TYPE_NO_GPS (0) once no fix came for FS_DATA_LOSS_T
(:mod:`autopilot.safety.sensor_data`), with 0 satellites.
"""

from __future__ import annotations

import math
from typing import Any

from mavcontract.presets import SensorParams
from mavcontract.udp import mavlink

__all__ = ["RawGps"]

_ENC = mavlink.MAVLink(None)
_UINT32_MAX = 2**32 - 1


class RawGps:
    """The last HIL_GPS of the vehicle, told as GPS_RAW_INT."""

    def __init__(self, noise: SensorParams) -> None:
        self.noise = noise
        self.latest: Any = None  # the vehicle's last HIL_GPS

    def message(self, fix_type: int) -> list[Any]:
        """GPS_RAW_INT of the last fix with ``fix_type`` (nothing before the first fix)."""
        m = self.latest
        if m is None:
            return []
        n = self.noise
        # the ground speed the receiver reports (UINT16_MAX: unknown, from vn/ve then)
        speed_m_s = (math.hypot(m.vn, m.ve) if m.vel == 65535 else m.vel) * 0.01
        cog = int(round(math.degrees(math.atan2(m.ve, m.vn)) % 360.0 * 100.0)) % 36000
        hdg_acc = math.degrees(math.atan2(n.gps_vel_noise_m_s, speed_m_s))
        sats = m.satellites_visible if fix_type > 0 else 0
        return [_ENC.gps_raw_int_encode(
            m.time_usec, fix_type, m.lat, m.lon, m.alt, m.eph, m.epv, m.vel, cog, sats,
            m.alt, _mm(n.gps_pos_noise_m), _mm(n.gps_alt_noise_m), _mm(n.gps_vel_noise_m_s),
            min(int(round(hdg_acc * 1e5)), _UINT32_MAX), 0,
        )]  # fmt: skip


def _mm(metres: float) -> int:
    """A length [m] (or speed [m/s]) in whole mm (mm/s), as a uint32 field."""
    return min(int(round(metres * 1000.0)), _UINT32_MAX)
