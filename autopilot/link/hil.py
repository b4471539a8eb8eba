"""HIL message contract between the simulated vehicle and the autopilot (PX4's).

Vehicle -> autopilot, every step (lockstep: the autopilot's clock is HIL_SENSOR
``time_usec``):

- HIL_GPS (113), at the GPS rate, sent before the step's HIL_SENSOR:
  lat/lon [degE7], alt [mm AMSL], vn/ve/vd [cm/s], eph/epv [cm], fix_type,
  satellites_visible.
- HIL_SENSOR (107): x/y/zacc [m/s^2] specific force FRD, x/y/zgyro [rad/s],
  x/y/zmag [gauss] FRD, abs_pressure [hPa], pressure_alt [m AMSL],
  temperature [degC], fields_updated bits (accel 0x7, gyro 0x38, mag 0x1C0,
  baro 0x1A00), id 0.
- HIL_STATE_QUATERNION (115), at 10 Hz: ground truth for logs, never for
  control (the vehicle's own log has the truth of every step).
- BATTERY_STATUS (147), at 10 Hz (``BATTERY_PERIOD_US``): the simulated pack
  (the battery lives in the vehicle: its charge follows the rotor power).
  voltages[] per cell [mV] (unused: UINT16_MAX), current_battery [cA],
  current_consumed [mAh], energy_consumed [hJ], battery_remaining [%,
  rounded down, so "under 7 %" reads as <= 6]. The autopilot forwards it to
  ground stations and runs its low-battery failsafe on it.

Autopilot -> vehicle, one per HIL_SENSOR: HIL_ACTUATOR_CONTROLS (93) with the
same ``time_usec``, controls[0..3] = rotor thrust / max rotor thrust in
[0, 1] (rotors 1-4 of the '+' layout), mode = 1 | 128 when armed, flags = 1
(lockstep).

Geodesy (NED <-> geodetic about the home point) is pymap3d's.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import pymap3d

from autopilot.estimation.estimator import Kind, Measurement
from autopilot.params import Home

__all__ = [
    "BARO_BITS",
    "BATTERY_PERIOD_US",
    "BatteryReading",
    "IMU_BITS",
    "LOCKSTEP_FLAG",
    "MAG_BITS",
    "geodetic_to_ned",
    "gps_measurement",
    "ned_to_geodetic",
    "pressure_hpa",
    "rotor_thrusts_from_controls",
    "battery_message",
    "battery_reading",
    "sensor_measurements",
]

IMU_BITS = 0x7 | 0x38
MAG_BITS = 0x1C0
BARO_BITS = 0x200 | 0x800 | 0x1000  # abs_pressure, pressure_alt, temperature
LOCKSTEP_FLAG = 1
ARMED_FLAG = 128
CUSTOM_MODE_FLAG = 1
BATTERY_PERIOD_US = 100_000
_NO_CELL = 65535


class BatteryReading(NamedTuple):
    """What a BATTERY_STATUS says: charge fraction [0, 1], pack voltage [V],
    current [A], charge used [mAh], energy used [J]."""

    remaining: float
    voltage_v: float
    current_a: float
    consumed_mah: float
    energy_j: float


def battery_message(mav: Any, remaining: float, voltage_v: float, current_a: float,
                    cells: int, energy_j: float) -> Any:  # fmt: skip
    """BATTERY_STATUS (id 0, LiPo) for a pack of ``cells`` cells."""
    cell_mv = int(round(1000.0 * voltage_v / cells))
    voltages = [min(cell_mv, _NO_CELL - 1)] * min(cells, 10) + [_NO_CELL] * max(0, 10 - cells)
    consumed_mah = energy_j / max(voltage_v, 1e-3) / 3.6
    return mav.battery_status_encode(
        0, 1, 1, 32767, voltages, int(round(current_a * 100.0)), int(round(consumed_mah)),
        int(round(energy_j / 100.0)), int(math.floor(remaining * 100.0)),
    )  # fmt: skip


def battery_reading(msg: Any) -> BatteryReading:
    """The autopilot's view of a BATTERY_STATUS (remaining NaN if the sender does not know)."""
    cells = [v for v in msg.voltages if v != _NO_CELL]
    pct = float(msg.battery_remaining)
    return BatteryReading(pct / 100.0 if pct >= 0 else math.nan, sum(cells) / 1000.0,
                          msg.current_battery / 100.0, float(msg.current_consumed),
                          msg.energy_consumed * 100.0)  # fmt: skip


def ned_to_geodetic(ned: np.ndarray, home: Home) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt m AMSL) of a NED point [m] relative to home."""
    lat, lon, alt = pymap3d.ned2geodetic(
        float(ned[0]), float(ned[1]), float(ned[2]), home.lat_deg, home.lon_deg, home.alt_m
    )
    return float(lat), float(lon), float(alt)


def geodetic_to_ned(lat: float, lon: float, alt: float, home: Home) -> np.ndarray:
    """NED [m] relative to home of a geodetic point (deg, deg, m AMSL)."""
    n, e, d = pymap3d.geodetic2ned(lat, lon, alt, home.lat_deg, home.lon_deg, home.alt_m)
    return np.array([n, e, d], dtype=float)


def pressure_hpa(alt_m: float) -> float:
    """ISA static pressure [hPa] at altitude [m AMSL] (troposphere)."""
    return 1013.25 * (1.0 - 2.25577e-5 * alt_m) ** 5.25588


def sensor_measurements(msg: Any, home: Home) -> list[Measurement]:
    """The IMU, magnetometer and barometer measurements of one HIL_SENSOR."""
    t = msg.time_usec * 1e-6
    bits = msg.fields_updated
    out = []
    if bits & IMU_BITS == IMU_BITS:
        z = np.array([msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
        out.append(Measurement(Kind.IMU, t, z))
    if bits & MAG_BITS == MAG_BITS:
        out.append(Measurement(Kind.MAG, t, np.array([msg.xmag, msg.ymag, msg.zmag], dtype=float)))
    if bits & BARO_BITS == BARO_BITS:
        out.append(Measurement(Kind.BARO, t, np.array([msg.pressure_alt - home.alt_m])))
    return out


def gps_measurement(msg: Any, home: Home) -> Measurement:
    """The GPS measurement (NED position and velocity) of one HIL_GPS."""
    ned = geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, home)
    vel = np.array([msg.vn, msg.ve, msg.vd], dtype=float) * 0.01
    z = np.concatenate([ned, vel]) if math.isfinite(float(ned.sum())) else np.full(6, np.nan)
    return Measurement(Kind.GPS, msg.time_usec * 1e-6, z, int(msg.fix_type))


def rotor_thrusts_from_controls(controls: Any, rotor_max_thrust_n: float) -> np.ndarray:
    """Rotor thrusts [N] (4,) of HIL_ACTUATOR_CONTROLS controls[0..3], each clamped
    to [0, 1] of the maximum; NaN reads as 0."""
    out = np.empty(4)
    for i in range(4):
        c = float(controls[i])
        out[i] = (min(1.0, c) if c > 0.0 else 0.0) * rotor_max_thrust_n  # NaN > 0 is False
    return out
