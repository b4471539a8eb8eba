"""The HIL contract between the simulated vehicle and the autopilot (PX4's messages).

Vehicle -> autopilot, every step, in one datagram (lockstep: the autopilot's
clock is HIL_SENSOR ``time_usec``, which the vehicle steps by the preset's
``ts_s``, 10 ms):

- HIL_GPS (113), at the GPS rate, before the step's HIL_SENSOR:
  lat/lon [degE7], alt [mm AMSL], vn/ve/vd [cm/s] NED, vel [cm/s] ground
  speed, eph/epv [cm], cog 65535 (unknown), fix_type (3 = 3D),
  satellites_visible.
- HIL_SENSOR (107): x/y/zacc [m/s^2] specific force FRD, x/y/zgyro [rad/s]
  FRD, x/y/zmag [gauss] FRD, abs_pressure [hPa] (ISA, :func:`pressure_hpa`),
  pressure_alt [m AMSL], temperature [degC], fields_updated bits (accel 0x7,
  gyro 0x38, mag 0x1C0, baro 0x200 | 0x800 | 0x1000: a group is new only when
  all its bits are set), id 0.
- HIL_STATE_QUATERNION (115), every ``TRUTH_PERIOD_US`` (10 Hz): ground truth
  for logs, never for control: attitude_quaternion [w, x, y, z] body FRD to
  NED, roll/pitch/yawspeed [rad/s] FRD, lat/lon [degE7], alt [mm AMSL],
  vx/vy/vz [cm/s] NED.
- BATTERY_STATUS (147), every ``BATTERY_PERIOD_US`` (10 Hz): the simulated
  pack (the battery lives in the vehicle: its charge follows the rotor
  power). voltages[] per cell [mV] (unused: UINT16_MAX), current_battery
  [cA], current_consumed [mAh], energy_consumed [hJ], battery_remaining [%,
  rounded down, so "under 7 %" reads as <= 6].

Autopilot -> vehicle:

- HEARTBEAT (1 Hz, wall clock) so a ``udpin`` vehicle learns where to send.
- HIL_ACTUATOR_CONTROLS (93), one per HIL_SENSOR, with the same
  ``time_usec``: controls[0..3] = rotor thrust / max rotor thrust in [0, 1]
  (rotors 1-4 of the '+' layout; NaN reads as 0), mode = 1 | 128 when armed,
  flags = 1 (lockstep).

Failure injection (both ways, only when a ground station asks for one):

- Autopilot -> vehicle: COMMAND_LONG (76) MAV_CMD_INJECT_FAILURE (420),
  target_component ``VEHICLE_COMPONENT_ID``, param1 failure unit
  (FAILURE_UNIT), param2 failure type (FAILURE_TYPE), param3 instance (0 =
  all; a motor: rotor 1-4), as the ground station sent them, and only if
  SYS_FAILURE_EN is 1 (else the autopilot refuses it itself, DENIED).
- Vehicle -> autopilot: COMMAND_ACK (77) for it, in the next step's
  datagram: ACCEPTED (in force from the next step's measurements on),
  UNSUPPORTED (a unit or type the vehicle does not simulate) or DENIED (no
  such instance); the autopilot passes that result on to the ground station.

Why COMMAND_LONG: the request is the ground station's own command, relayed
unchanged to the component that makes the measurements (MAVLink's component
addressing), and COMMAND_ACK brings back MAVLink's standard result codes, so
the contract needs no message of its own. PX4 SITL does the same inside one
process: the simulator takes the vehicle_command and acknowledges it.
What each failure does to HIL_SENSOR / HIL_GPS and to the motors is
:mod:`sim.failures`.

Geodesy (NED <-> geodetic about the home point) is :mod:`mavcontract.geodesy`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from mavcontract.frames import (
    BatteryStatus,
    Frame,
    HilActuatorControls,
    HilGps,
    HilSensor,
    HilStateQuaternion,
)
from mavcontract.geodesy import Home, geodetic_to_ned, ned_to_geodetic, pressure_hpa

__all__ = [
    "ARMED_FLAG",
    "BARO_BITS",
    "BATTERY_PERIOD_US",
    "CUSTOM_MODE_FLAG",
    "BatteryReading",
    "GpsFix",
    "IMU_BITS",
    "LOCKSTEP_FLAG",
    "MAG_BITS",
    "SensorSample",
    "TRUTH_PERIOD_US",
    "VEHICLE_COMPONENT_ID",
    "actuator_controls",
    "battery_message",
    "battery_reading",
    "decode_gps",
    "decode_sensor",
    "decode_truth",
    "encode_gps",
    "encode_sensor",
    "encode_truth",
    "rotor_thrusts_from_controls",
]

IMU_BITS = 0x7 | 0x38
MAG_BITS = 0x1C0
BARO_BITS = 0x200 | 0x800 | 0x1000  # abs_pressure, pressure_alt, temperature
LOCKSTEP_FLAG = 1
ARMED_FLAG = 128
CUSTOM_MODE_FLAG = 1
BATTERY_PERIOD_US = 100_000
TRUTH_PERIOD_US = 100_000
VEHICLE_COMPONENT_ID = 51  # the vehicle's MAVLink component (a free id, not the autopilot's 1)
_NO_CELL = 65535


class BatteryReading(NamedTuple):
    """What a BATTERY_STATUS says: charge fraction [0, 1], pack voltage [V],
    current [A], charge used [mAh], energy used [J]."""

    remaining: float
    voltage_v: float
    current_a: float
    consumed_mah: float
    energy_j: float


def battery_message(remaining: float, voltage_v: float, current_a: float, cells: int,
                    energy_j: float) -> Frame:  # fmt: skip
    """BATTERY_STATUS (id 0, LiPo) for a pack of ``cells`` cells."""
    cell_mv = int(round(1000.0 * voltage_v / cells))
    voltages = [min(cell_mv, _NO_CELL - 1)] * min(cells, 10) + [_NO_CELL] * max(0, 10 - cells)
    consumed_mah = energy_j / max(voltage_v, 1e-3) / 3.6
    return BatteryStatus(
        0, 1, 1, 32767, voltages, int(round(current_a * 100.0)), int(round(consumed_mah)),
        int(round(energy_j / 100.0)), int(math.floor(remaining * 100.0)), 0, 0, [0] * 4, 0, 0,
    )  # fmt: skip


def battery_reading(msg: Any) -> BatteryReading:
    """The autopilot's view of a BATTERY_STATUS (remaining NaN if the sender does not know)."""
    cells = [v for v in msg.voltages if v != _NO_CELL]
    pct = float(msg.battery_remaining)
    return BatteryReading(pct / 100.0 if pct >= 0 else math.nan, sum(cells) / 1000.0,
                          msg.current_battery / 100.0, float(msg.current_consumed),
                          msg.energy_consumed * 100.0)  # fmt: skip


def rotor_thrusts_from_controls(controls: Any, rotor_max_thrust_n: float) -> np.ndarray:
    """Rotor thrusts [N] (4,) of HIL_ACTUATOR_CONTROLS controls[0..3], each clamped
    to [0, 1] of the maximum; NaN reads as 0."""
    return np.array(
        [(c if c < 1.0 else 1.0) * rotor_max_thrust_n if c > 0.0 else 0.0 for c in controls[0:4]]
    )  # NaN > 0 is False


class SensorSample(NamedTuple):
    """What one HIL_SENSOR carries, as plain values: time [s], and for each group
    that is new this step (else None) IMU (6,) = specific force [m/s^2] FRD then
    rates [rad/s] FRD, magnetic field (3,) [gauss] FRD, baro altitude [m AMSL]."""

    t: float
    imu: np.ndarray | None
    mag: np.ndarray | None
    baro_alt_m: float | None


class GpsFix(NamedTuple):
    """What one HIL_GPS carries: time [s], NED position [m] about home and NED
    velocity [m/s] as one (6,) vector (NaN where the fix has no finite position),
    fix type and satellites."""

    t: float
    ned_vel: np.ndarray
    fix_type: int
    satellites: int


def encode_sensor(t_us: int, acc: np.ndarray, gyro: np.ndarray, mag: np.ndarray,
                  alt_amsl_m: float, bits: int) -> Frame:  # fmt: skip
    """HIL_SENSOR of one step (units as the module docstring says)."""
    return HilSensor(
        t_us, *acc, *gyro, *mag, pressure_hpa(alt_amsl_m), 0.0, alt_amsl_m, 20.0, bits, 0
    )


def decode_sensor(msg: Any) -> SensorSample:
    """The groups of one HIL_SENSOR that its ``fields_updated`` bits mark new."""
    bits = msg.fields_updated
    imu = mag = baro = None
    if bits & IMU_BITS == IMU_BITS:
        imu = np.array([msg.xacc, msg.yacc, msg.zacc, msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
    if bits & MAG_BITS == MAG_BITS:
        mag = np.array([msg.xmag, msg.ymag, msg.zmag], dtype=float)
    if bits & BARO_BITS == BARO_BITS:
        baro = float(msg.pressure_alt)
    return SensorSample(msg.time_usec * 1e-6, imu, mag, baro)


def encode_gps(t_us: int, fix_type: int, ned: np.ndarray, vel: np.ndarray, satellites: int,
               home: Home) -> Frame:  # fmt: skip
    """HIL_GPS of a fix at NED ``ned`` [m] about home, moving at NED ``vel`` [m/s]."""
    lat, lon, alt = ned_to_geodetic(ned, home)
    vn, ve, vd = (int(round(v * 100.0)) for v in vel)
    speed = int(round(math.hypot(vel[0], vel[1]) * 100.0))
    return HilGps(
        t_us, fix_type, int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
        30, 50, min(speed, 65534), vn, ve, vd, 65535, satellites, 0, 0,
    )  # fmt: skip


def decode_gps(msg: Any, home: Home) -> GpsFix:
    """One HIL_GPS about ``home``."""
    ned = geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, home)
    vel = np.array([msg.vn, msg.ve, msg.vd], dtype=float) * 0.01
    z = np.concatenate([ned, vel]) if math.isfinite(float(ned.sum())) else np.full(6, np.nan)
    return GpsFix(msg.time_usec * 1e-6, z, int(msg.fix_type), int(msg.satellites_visible))


def encode_truth(t_us: int, state: np.ndarray, home: Home) -> Frame:
    """HIL_STATE_QUATERNION of a state 13-vector (x NED, v NED, q [x, y, z, w], w FRD)."""
    lat, lon, alt = ned_to_geodetic(state[0:3], home)
    q = state[6:10]
    return HilStateQuaternion(
        t_us, [q[3], q[0], q[1], q[2]], *state[10:13],
        int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
        *(int(round(v * 100.0)) for v in state[3:6]), 0, 0, 0, 0, 0,
    )  # fmt: skip


def actuator_controls(t_us: int, thrust_fractions: list[float],
                      armed: bool) -> Frame:  # fmt: skip
    """HIL_ACTUATOR_CONTROLS answering the step ``t_us``: rotor thrust fractions (4,)
    in controls[0..3], the other 12 zero; mode and flags as the module docstring says."""
    mode = CUSTOM_MODE_FLAG | (ARMED_FLAG if armed else 0)
    return HilActuatorControls(t_us, thrust_fractions + [0.0] * 12, mode, LOCKSTEP_FLAG)


def decode_truth(msg: Any, home: Home) -> np.ndarray:
    """The state 13-vector (layout of :func:`encode_truth`) of a HIL_STATE_QUATERNION."""
    s = np.zeros(13)
    s[0:3] = geodetic_to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, home)
    s[3:6] = np.array([msg.vx, msg.vy, msg.vz], dtype=float) * 0.01
    w, x, y, z = msg.attitude_quaternion
    s[6:10] = [x, y, z, w]
    s[10:13] = [msg.rollspeed, msg.pitchspeed, msg.yawspeed]
    return s
