"""A pymavlink ground station whose waits are bounded in autopilot time, as PX4's tester's are.

A reader thread keeps what the SITL sends: the autopilot's clock (time_boot_ms
of its telemetry, which is sim time), the last message of each type,
STATUSTEXTs, COMMAND_ACKs and ground-truth samples. :meth:`Ground.wait`
gives up after so many seconds of *sim* time, so a test holds at any speed-up
and on a busy machine; only a SITL whose clock stops altogether (dead, or
starved for ``STALLED_WALL_S``) fails it on the wall clock, and it says so.
"""

from __future__ import annotations

import math
import struct
import threading
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

from mavcontract.presets import Home

M = mavutil.mavlink
STALLED_WALL_S = 60.0  # wall seconds with no new sim time: the SITL is gone
CLOCKED = ("ATTITUDE", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "NAMED_VALUE_FLOAT")


class Ground:
    """A ground station on ``udpin:127.0.0.1:<port>`` (the autopilot's ``--gcs`` target)."""

    def __init__(self, port: int) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                               source_component=190)  # fmt: skip
        self.t_s = -math.inf  # autopilot time [s] of the newest telemetry
        self.last: dict[str, Any] = {}
        self.texts: list[tuple[float, str]] = []  # (sim time, text)
        self.acks: list[Any] = []
        self.mission: list[Any] = []  # MISSION_REQUEST_INT and MISSION_ACK
        self.reached: list[int] = []  # MISSION_ITEM_REACHED seqs
        self.truth: list[tuple[float, Any]] = []  # (sim time at arrival, HIL_STATE_QUATERNION)
        self.lock = threading.Lock()
        self._stop = False
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        while not self._stop:
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is None:
                continue
            kind = m.get_type()
            with self.lock:
                self.last[kind] = m
                if kind in CLOCKED:
                    self.t_s = max(self.t_s, m.time_boot_ms * 1e-3)
                elif kind == "STATUSTEXT":
                    self.texts.append((self.t_s, m.text))
                elif kind == "COMMAND_ACK":
                    self.acks.append(m)
                elif kind == "HIL_STATE_QUATERNION":
                    self.truth.append((self.t_s, m))
                elif kind in ("MISSION_REQUEST_INT", "MISSION_ACK"):
                    self.mission.append(m)
                elif kind == "MISSION_ITEM_REACHED":
                    self.reached.append(m.seq)

    def close(self) -> None:
        self._stop = True
        self._reader.join(timeout=2.0)
        self.conn.close()

    # -- waiting, in sim time ----------------------------------------------------------
    def wait(self, cond: Callable[[], Any], sim_s: float, what: str) -> Any:
        """cond()'s first true value within ``sim_s`` of autopilot time from now."""
        start = self.t_s
        seen, seen_wall = start, time.monotonic()
        while True:
            got = cond()
            if got:
                return got
            now = self.t_s
            if math.isfinite(start) and now - start > sim_s:
                texts = [t for _, t in self.texts[-6:]]
                raise AssertionError(f"no {what} within {sim_s:g} s of sim time; said {texts}")
            if now > seen:
                seen, seen_wall = now, time.monotonic()
            elif time.monotonic() - seen_wall > STALLED_WALL_S:
                raise AssertionError(f"sim time stopped at {now:.2f} s waiting for {what}")
            if not math.isfinite(start) and math.isfinite(now):
                start = now  # the clock's first reading
            time.sleep(0.005)

    def connected(self) -> bool:
        """The autopilot has been heard (so replies can reach it) and its clock runs."""
        return "HEARTBEAT" in self.last and math.isfinite(self.t_s)

    def said(self, text: str, since_s: float = -math.inf) -> bool:
        with self.lock:
            return any(text in t for ts, t in self.texts if ts >= since_s)

    def armed(self) -> bool:
        hb = self.last.get("HEARTBEAT")
        return hb is not None and bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def px4_sub_mode(self) -> int:
        """The PX4 AUTO sub-mode of the last HEARTBEAT (custom_mode >> 24)."""
        hb = self.last.get("HEARTBEAT")
        return -1 if hb is None else int(hb.custom_mode) >> 24

    # -- commands ----------------------------------------------------------------------
    def command(self, cmd: int, *params: float, sim_s: float = 2.0) -> int:
        """COMMAND_LONG to the autopilot; the result of its COMMAND_ACK."""
        p = list(params) + [0.0] * (7 - len(params))
        with self.lock:
            before = len(self.acks)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = self.wait(lambda: next((a for a in self.acks[before:] if a.command == cmd), None),
                        sim_s, f"COMMAND_ACK of {cmd}")  # fmt: skip
        return int(ack.result)

    def set_param(self, name: str, value: float, integer: bool) -> None:
        """PARAM_SET (integers bytewise, as PX4) and wait for the PARAM_VALUE echo."""
        raw = struct.unpack("<f", struct.pack("<i", int(value)))[0] if integer else value
        ptype = M.MAV_PARAM_TYPE_INT32 if integer else M.MAV_PARAM_TYPE_REAL32
        self.last.pop("PARAM_VALUE", None)
        self.conn.mav.param_set_send(1, 1, name.encode(), raw, ptype)

        def echoed() -> bool:
            pv = self.last.get("PARAM_VALUE")
            return pv is not None and pv.param_id == name and pv.param_value == raw

        self.wait(echoed, 2.0, f"{name} set")

    def upload(self, items: list[tuple[int, float, float, float, float]]) -> None:
        """A mission of (command, param1, lat, lon, relative alt [m]) items, frame
        GLOBAL_RELATIVE_ALT_INT, answered request by request until MISSION_ACK."""
        with self.lock:
            self.mission.clear()
        self.conn.mav.mission_count_send(1, 1, len(items), 0)
        sent: set[int] = set()

        def step() -> Any:
            with self.lock:
                pending, self.mission[:] = list(self.mission), []
            for m in pending:
                if m.get_type() == "MISSION_ACK":
                    return m
                if m.get_type() == "MISSION_REQUEST_INT" and 0 <= m.seq < len(items):
                    cmd, p1, lat, lon, alt = items[m.seq]
                    self.conn.mav.mission_item_int_send(
                        1, 1, m.seq, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, cmd, int(m.seq == 0), 1,
                        p1, 0.0, 0.0, math.nan, int(round(lat * 1e7)), int(round(lon * 1e7)),
                        alt, 0)  # fmt: skip
                    sent.add(m.seq)
            return None

        ack = self.wait(step, 5.0, "MISSION_ACK")
        assert ack.type == M.MAV_MISSION_ACCEPTED and sent == set(range(len(items))), ack

    def request_interval(self, msg_id: int, hz: float) -> int:
        return self.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 1e6 / hz)

    # -- the vehicle's true state --------------------------------------------------------
    def truth_alt_m(self, home_alt_m: float) -> float:
        """Height above home [m] of the last ground-truth sample (NaN: none yet)."""
        with self.lock:
            return self.truth[-1][1].alt * 1e-3 - home_alt_m if self.truth else math.nan


# -- what the failure-injection tests share (test_px4_sitl, test_stuck_sitl) -----------
HOME = Home()  # the SITL's default home
INJECT = M.MAV_CMD_INJECT_FAILURE
GPS_U, BARO, MAG, MOTOR = (M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_UNIT_SENSOR_BARO,
                           M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_UNIT_SYSTEM_MOTOR)  # fmt: skip
CLIMB_MARGIN_M = 0.5  # how far over its height at injection the vehicle may rise (noise, lag)


def health(g: Ground, bit: int) -> bool:
    """The SYS_STATUS health bit ``bit`` is set in the last SYS_STATUS."""
    s = g.last.get("SYS_STATUS")
    return s is not None and bool(s.onboard_control_sensors_health & bit)


def armable(g: Ground) -> bool:
    return health(g, M.MAV_SYS_STATUS_PREARM_CHECK)


def arm(g: Ground, within_s: float) -> None:
    """ARM as a ground station does: again while a passing pre-arm failure refuses it
    (the estimator's test ratio settling after a restored sensor), in autopilot time."""
    cmd = M.MAV_CMD_COMPONENT_ARM_DISARM
    g.wait(lambda: armable(g) and g.command(cmd, 1) == M.MAV_RESULT_ACCEPTED, within_s, "armed")


def offset(north_m: float, east_m: float = 0.0) -> tuple[float, float]:
    """Latitude, longitude [deg] ``north_m``, ``east_m`` from HOME."""
    lat = HOME.lat_deg + north_m / 111_120.0
    return lat, HOME.lon_deg + east_m / (111_120.0 * math.cos(math.radians(HOME.lat_deg)))


def gps_fails_on_a_mission(g: Ground, kind: int, within_s: float) -> tuple[float, float, int]:
    """Take off to 5 m on a 40 m mission north and inject GPS failure ``kind`` 5 m into
    the leg: (autopilot time [s], true height [m], ground-truth samples so far) then."""
    far = offset(40.0)
    g.upload([(M.MAV_CMD_NAV_TAKEOFF, 0.0, HOME.lat_deg, HOME.lon_deg, 5.0),
              (M.MAV_CMD_NAV_WAYPOINT, 0.0, *far, 5.0),
              (M.MAV_CMD_NAV_LAND, 0.0, *far, 0.0)])  # fmt: skip
    g.reached.clear()
    arm(g, within_s)
    assert g.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: 0 in g.reached, 20.0, "the takeoff item reached")
    g.wait(lambda: g.last["LOCAL_POSITION_NED"].x > 5.0, 10.0, "5 m flown north")
    t0, h0 = g.t_s, g.truth_alt_m(HOME.alt_m)
    assert h0 > 4.0, h0
    assert g.command(INJECT, GPS_U, kind, 0) == M.MAV_RESULT_ACCEPTED
    with g.lock:
        return t0, h0, len(g.truth)
