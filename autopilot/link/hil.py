"""The autopilot's reading of the HIL contract (:mod:`mavcontract.hil`): estimator measurements."""

from __future__ import annotations

from typing import Any

import numpy as np

from autopilot.estimation.estimator import Kind, Measurement
from mavcontract.hil import decode_gps, decode_sensor
from mavcontract.presets import Home

__all__ = ["gps_measurement", "sensor_measurements"]


def sensor_measurements(msg: Any, home: Home) -> list[Measurement]:
    """The IMU, magnetometer and barometer measurements of one HIL_SENSOR
    (barometer as altitude above home [m])."""
    s = decode_sensor(msg)
    out = []
    if s.imu is not None:
        out.append(Measurement(Kind.IMU, s.t, s.imu))
    if s.mag is not None:
        out.append(Measurement(Kind.MAG, s.t, s.mag))
    if s.baro_alt_m is not None:
        out.append(Measurement(Kind.BARO, s.t, np.array([s.baro_alt_m - home.alt_m])))
    return out


def gps_measurement(msg: Any, home: Home) -> Measurement:
    """The GPS measurement (NED position and velocity) of one HIL_GPS."""
    fix = decode_gps(msg, home)
    return Measurement(Kind.GPS, fix.t, fix.ned_vel, fix.fix_type)
