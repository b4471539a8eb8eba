"""OFFBOARD setpoints and Go to on the ground-station link, read as PX4 reads them.

SET_POSITION_TARGET_LOCAL_NED (only for system 0 or ours, component 0 or 1):

- MAV_FRAME_LOCAL_NED: x, y, z [m], vx, vy, vz [m/s], afx, afy, afz [m/s^2],
  each axis given unless its type_mask "ignore" bit is set;
- MAV_FRAME_BODY_NED: velocity and acceleration in the body frame, rotated
  into NED by the estimated attitude (an ignored axis counts as 0 while
  another of its group is given); no position;
- yaw [rad] and yaw_rate [rad/s] unless their ignore bits are set;
- any other frame, acceleration with FORCE_SET, or nothing given at all is
  refused with a critical STATUSTEXT (said once until a setpoint is taken).

SET_POSITION_TARGET_GLOBAL_INT: the position (lat_int, lon_int degE7, alt
[m]) is given when none of its ignore bits is set, in MAV_FRAME_GLOBAL_INT
(alt above mean sea level) or MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (alt above
home); MAV_FRAME_GLOBAL_TERRAIN_ALT_INT needs a terrain altitude this
vehicle does not have and is refused. Velocity and acceleration are NED.

Each accepted setpoint goes, with the autopilot time it arrived at, to the
flight manager's :class:`~autopilot.flight.offboard.SetpointStream`, in any
mode: PX4 counts the stream before OFFBOARD is entered.

MAV_CMD_DO_REPOSITION (COMMAND_LONG or COMMAND_INT), as PX4's Hold mode
takes it: param1 ground speed [m/s] (-1, 0 or NaN: the speed in force),
param4 yaw [rad: PX4 reads it so, and MAVSDK sends radians] (NaN: keep the
heading), latitude, longitude [deg] (NaN: stay over the current position) and
altitude (NaN: keep it). COMMAND_LONG: param5/6 degrees (PX4 also takes
degE7 there), param7 above mean sea level. COMMAND_INT: x, y degE7 (INT32_MAX:
not given), z by frame: MAV_FRAME_GLOBAL(_INT) above mean sea level,
MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT) above home; other frames are DENIED. The
vehicle flies there and holds (HOLD, PX4's AUTO.LOITER) whether or not
param2 asks for the mode change: here a Go to is always a Hold.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np

from autopilot.control.rotation import quat_to_rot
from autopilot.core import Autopilot
from autopilot.flight.offboard import Setpoint
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.presets import Home
from mavcontract.udp import mavlink

__all__ = ["OffboardLink", "decode_setpoint", "reposition_target"]

M = mavlink
SETPOINT_MESSAGES = ("SET_POSITION_TARGET_LOCAL_NED", "SET_POSITION_TARGET_GLOBAL_INT")
_POS_BITS = (M.POSITION_TARGET_TYPEMASK_X_IGNORE, M.POSITION_TARGET_TYPEMASK_Y_IGNORE,
             M.POSITION_TARGET_TYPEMASK_Z_IGNORE)  # fmt: skip
_VEL_BITS = (M.POSITION_TARGET_TYPEMASK_VX_IGNORE, M.POSITION_TARGET_TYPEMASK_VY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_VZ_IGNORE)  # fmt: skip
_ACC_BITS = (M.POSITION_TARGET_TYPEMASK_AX_IGNORE, M.POSITION_TARGET_TYPEMASK_AY_IGNORE,
             M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)  # fmt: skip
_INT32_MAX = 2**31 - 1
_AMSL_FRAMES = (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT)
_RELATIVE_FRAMES = (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT)
Texts = list[tuple[str, int]]


def _axes(mask: int, bits: tuple[int, int, int], values: tuple[float, float, float]) -> np.ndarray:
    """The three values, NaN where ``mask`` has the axis's ignore bit."""
    return np.array([math.nan if mask & b else float(v) for b, v in zip(bits, values, strict=True)])


def decode_setpoint(m: Any, home: Home, q_xyzw: np.ndarray | None) -> Setpoint | str:
    """A SET_POSITION_TARGET_* message as a :class:`Setpoint` (world NED), or why it is
    refused. ``q_xyzw`` is the estimated attitude (BODY_NED); ``home`` the local origin."""
    kind, mask = m.get_type(), int(m.type_mask)
    vel = _axes(mask, _VEL_BITS, (m.vx, m.vy, m.vz))
    acc = _axes(mask, _ACC_BITS, (m.afx, m.afy, m.afz))
    pos = np.full(3, math.nan)
    frame = int(m.coordinate_frame)
    if kind == "SET_POSITION_TARGET_LOCAL_NED":
        if frame == M.MAV_FRAME_LOCAL_NED:
            pos = _axes(mask, _POS_BITS, (m.x, m.y, m.z))
        elif frame == M.MAV_FRAME_BODY_NED:
            if q_xyzw is None:
                return f"{kind}: body frame before an attitude estimate"
            rot = quat_to_rot(np.asarray(q_xyzw, dtype=float))
            vel = rot @ np.nan_to_num(vel) if np.isfinite(vel).any() else vel
            acc = rot @ np.nan_to_num(acc) if np.isfinite(acc).any() else acc
        else:
            return f"{kind} coordinate frame {frame} unsupported"
    elif not any(mask & b for b in _POS_BITS):
        if frame == M.MAV_FRAME_GLOBAL_INT:
            alt = float(m.alt)
        elif frame == M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
            alt = home.alt_m + float(m.alt)
        elif frame == M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT:
            return f"{kind}: no terrain altitude (frame {frame})"
        else:
            return f"{kind} invalid coordinate frame {frame}"
        pos = geodetic_to_ned(m.lat_int * 1e-7, m.lon_int * 1e-7, alt, home)
    given = [np.isfinite(q).any() for q in (pos, vel, acc)]
    if given[2] and mask & M.POSITION_TARGET_TYPEMASK_FORCE_SET:
        return f"{kind} force not supported"
    if not any(given):
        return f"{kind} invalid"
    yaw = math.nan if mask & M.POSITION_TARGET_TYPEMASK_YAW_IGNORE else float(m.yaw)
    rate = math.nan if mask & M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE else float(m.yaw_rate)
    values = np.concatenate([pos, vel, acc, [yaw, rate]])
    if np.isinf(values).any():
        return f"{kind} invalid (infinite value)"
    return Setpoint(pos, vel, acc, yaw, rate)


Target = tuple[np.ndarray, float, float | None]


def reposition_target(m: Any, home: Home, here: np.ndarray) -> Target | str:
    """A DO_REPOSITION's point [m, NED], speed [m/s] and yaw [rad] (None: keep), or why
    it is refused; ``here`` [m, NED] fills a latitude/longitude or altitude not given."""
    if m.get_type() == "COMMAND_INT":
        frame = int(m.frame)
        if frame in _AMSL_FRAMES:
            base = 0.0
        elif frame in _RELATIVE_FRAMES:
            base = home.alt_m
        else:
            return f"go to: frame {frame} unsupported"
        lat = math.nan if m.x == _INT32_MAX else m.x * 1e-7
        lon = math.nan if m.y == _INT32_MAX else m.y * 1e-7
        alt = base + float(m.z)
    else:
        lat, lon, alt = (float(v) for v in (m.param5, m.param6, m.param7))
        lat, lon = (v / 1e7 if abs(v) >= 1000.0 else v for v in (lat, lon))  # PX4: degE7 too
    target = np.array(here, dtype=float)
    if math.isfinite(lat) and math.isfinite(lon):
        if not (abs(lat) <= 90.0 and abs(lon) <= 180.0):
            return f"go to: no such place ({lat:g}, {lon:g})"
        target[0:2] = geodetic_to_ned(lat, lon, home.alt_m, home)[0:2]
    if math.isfinite(alt):
        target[2] = geodetic_to_ned(home.lat_deg, home.lon_deg, alt, home)[2]
    elif not math.isnan(alt):
        return "go to: altitude not finite"
    yaw = float(m.param4)
    return target, float(m.param1), (yaw if math.isfinite(yaw) else None)


class OffboardLink:
    """Setpoints and Go to for one autopilot ``ap`` (its flight manager), at the
    autopilot time ``clock()`` [s]; ``system_id`` is ours."""

    def __init__(self, ap: Autopilot, home: Home, system_id: int,
                 clock: Callable[[], float]) -> None:  # fmt: skip
        self.ap, self.home, self.system_id, self.clock = ap, home, system_id, clock
        self._said: str | None = None  # the last refusal said (once until one is taken)

    def setpoint(self, m: Any) -> Texts:
        """Take a SET_POSITION_TARGET_*; what to say (a refusal, once)."""
        if m.target_system not in (0, self.system_id) or m.target_component not in (0, 1):
            return []
        manager = self.ap.manager
        if manager is None:  # a named reference flies: no setpoints taken
            return []
        est = self.ap.estimate
        got = decode_setpoint(m, self.home, None if est is None else est.q)
        if isinstance(got, str):
            if got == self._said:
                return []
            self._said = got
            return [(got[:50], M.MAV_SEVERITY_CRITICAL)]
        self._said = None
        manager.setpoints.push(self.clock(), got)
        return []

    def reposition(self, m: Any) -> tuple[int, Texts]:
        """DO_REPOSITION: (MAV_RESULT, STATUSTEXTs)."""
        manager, est = self.ap.manager, self.ap.estimate
        if manager is None:
            return M.MAV_RESULT_DENIED, [("go to refused: flying a named reference",
                                          M.MAV_SEVERITY_WARNING)]  # fmt: skip
        if not self.ap.armed or est is None:
            return M.MAV_RESULT_DENIED, [("go to refused: not armed", M.MAV_SEVERITY_WARNING)]
        got = reposition_target(m, self.home, np.array(est.x))
        if isinstance(got, str):
            return M.MAV_RESULT_DENIED, [(got[:50], M.MAV_SEVERITY_WARNING)]
        point, speed, yaw = got
        t = self.clock()
        why = manager.reposition(point, speed, yaw, t, est)
        if why:
            return M.MAV_RESULT_DENIED, [(f"go to refused: {why}"[:50], M.MAV_SEVERITY_WARNING)]
        self.ap.controller.supervisor.proactive.reset()  # a new reference, not a manoeuvre
        n, e, d = point
        return M.MAV_RESULT_ACCEPTED, [(f"go to N {n:.1f} E {e:.1f} alt {-d:.1f} m",
                                        M.MAV_SEVERITY_INFO)]  # fmt: skip
