"""Flying a mission from the ground: arm, AUTO.MISSION (takeoff, waypoints, land), auto-disarm.

The vehicle starts on the ground at home (``--fly none``); a pymavlink ground
station uploads the mission, arms, switches to AUTO.MISSION as MAVSDK does
(DO_SET_MODE, PX4 custom mode 4/4) and watches MISSION_ITEM_REACHED.
"""

from __future__ import annotations

import math
import time

import pytest
from pymavlink import mavutil

from autopilot.flight.modes import TRANSITIONS, Mode, Request, next_mode
from gcs.link import upload_mission
from gcs.missionfile import FileItem
from gcs.sitl import Sitl, SitlConfig

M = mavutil.mavlink
LAT0, LON0 = 47.397742, 8.545594
NAN = math.nan


# (message, current, request, expected) for every transition the table allows, and some it refuses
CASES = [
    ("takeoff from the ground", Mode.STANDBY, Request.TAKEOFF, Mode.TAKEOFF),
    ("mission from the ground: its takeoff first", Mode.STANDBY, Request.MISSION, Mode.MISSION),
    ("no landing from the ground", Mode.STANDBY, Request.LAND, None),
    ("no RTL from the ground", Mode.STANDBY, Request.RTL, None),
    ("takeoff done: hold", Mode.TAKEOFF, Request.DONE, Mode.HOLD),
    ("mission done: hold", Mode.MISSION, Request.DONE, Mode.HOLD),
    ("RTL done: land", Mode.RTL, Request.DONE, Mode.LAND),
    ("landed: standby", Mode.LAND, Request.LANDED, Mode.STANDBY),
    ("hold to mission", Mode.HOLD, Request.MISSION, Mode.MISSION),
    ("mission to hold (pause)", Mode.MISSION, Request.HOLD, Mode.HOLD),
    ("land interrupts a mission", Mode.MISSION, Request.LAND, Mode.LAND),
    ("RTL interrupts a mission", Mode.MISSION, Request.RTL, Mode.RTL),
    ("no takeoff while flying a mission", Mode.MISSION, Request.TAKEOFF, None),
    ("no mission while landing", Mode.LAND, Request.MISSION, None),
]  # fmt: skip


@pytest.mark.parametrize(("msg", "current", "asked", "expected"), CASES)
def test_mode_table(msg: str, current: Mode, asked: Request, expected: Mode | None) -> None:
    assert next_mode(current, asked) is expected, msg


def test_every_airborne_mode_can_land_and_hold() -> None:
    for mode in Mode:
        if mode is Mode.STANDBY:
            continue
        assert (mode, Request.LAND) in TRANSITIONS, mode
        assert (mode, Request.HOLD) in TRANSITIONS, mode


def _square(alt: float) -> list[FileItem]:
    items = [FileItem(3, 22, (0, 0, 0, NAN), LAT0, LON0, alt)]
    for dn, de in [(5, 0), (5, 5), (0, 5), (0, 0)]:
        lat = LAT0 + dn / 111_120.0
        lon = LON0 + de / (111_120.0 * math.cos(math.radians(LAT0)))
        items.append(FileItem(3, 16, (0, 0, 0, NAN), lat, lon, alt))
    items.append(FileItem(3, 21, (0, 0, 0, NAN), LAT0, LON0, 0.0))
    return items


def test_fly_a_mission_from_the_ground() -> None:
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = gcs.port.getsockname()[1]
    cfg = SitlConfig(fly="none", speed="4", gcs=[f"udpout:127.0.0.1:{port}"])

    def command(cmd: int, *p: float) -> int:
        gcs.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=5,
                             condition=f"COMMAND_ACK.command=={cmd}")  # fmt: skip
        assert ack is not None, f"no ack for {cmd}"
        return int(ack.result)

    try:
        with Sitl(cfg) as sitl:
            assert gcs.wait_heartbeat(timeout=30) is not None
            end = time.monotonic() + 60
            while time.monotonic() < end:  # pre-arm: the EKF has aligned on the ground
                st = gcs.recv_match(type="SYS_STATUS", blocking=True, timeout=2)
                if (
                    st is not None
                    and st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK
                ):
                    break
            upload_mission(gcs, _square(3.0))
            assert command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
            assert command(M.MAV_CMD_DO_SET_MODE, 1 | 128, 4, 4) == M.MAV_RESULT_ACCEPTED
            reached: list[int] = []
            max_alt = 0.0
            disarmed = False
            end = time.monotonic() + 120
            while time.monotonic() < end and not disarmed:
                kinds = ["MISSION_ITEM_REACHED", "HEARTBEAT", "GLOBAL_POSITION_INT"]
                m = gcs.recv_match(type=kinds, blocking=True, timeout=1)
                if m is None:
                    continue
                kind = m.get_type()
                if kind == "MISSION_ITEM_REACHED" and m.seq not in reached:
                    reached.append(m.seq)
                elif kind == "GLOBAL_POSITION_INT":
                    max_alt = max(max_alt, m.relative_alt / 1000.0)
                elif kind == "HEARTBEAT" and m.get_srcComponent() == 1 and reached:
                    disarmed = not m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED
            assert reached == list(range(6)), sitl.text("autopilot")
            assert 2.5 < max_alt < 4.0
            assert disarmed, "the vehicle did not land and disarm"
            assert sitl.wait_for("autopilot", "mode land", timeout_s=10)
    finally:
        gcs.close()
