"""Mission completion, fences and rally points with MAVSDK, against one SITL.

The SITL (``--speed 8``, lockstep, a state directory) sends to two ground
links: MAVSDK's (Mission, Geofence, MissionRaw, Action, Telemetry) and a
pymavlink ground station that keeps everything heard with the autopilot's
time, which bounds every wait (PX4's tester style). In order:

1. A two-waypoint mission (3 m up, 6 m out) ending in RTL (MAVSDK's
   ``set_return_to_launch_after_mission``), paused during the 30 s hold at its
   first item and resumed: MISSION_CURRENT goes NOT_STARTED -> ACTIVE -> PAUSED -> ACTIVE
   -> COMPLETE, the RTL item is reported reached, MAVSDK's
   ``is_mission_finished`` turns true, and the vehicle returns, lands at home
   and disarms.
2. Geofence upload / download / clear with MAVSDK's geofence plugin (an
   inclusion polygon and an exclusion circle), the list kept in fence.json.
3. An inclusion circle of 8 m about home, a mission to 20 m north: the
   breach triggers GF_ACTION (hold) before 8 m + a margin; then RTL home.
4. A rally point 14 m north (MissionRaw, downloaded back), a mission to 18 m
   north, then RTL: the vehicle lands at the rally point (nearer than home).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from sitl_ground import Ground, M

from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import Home

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.geofence import (  # noqa: E402
    Circle,
    FenceType,
    Geofence,
    GeofenceData,
    Point,
    Polygon,
)
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.mission_raw import MissionItem as RawItem  # noqa: E402
from mavsdk.plugins.mission_raw import MissionRaw  # noqa: E402
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

LAT0, LON0 = Home().lat_deg, Home().lon_deg
NAN = math.nan
M_LAT = 1.0 / 111_195.0  # degrees of latitude per metre (near enough at 3-20 m)
M_LON = M_LAT / math.cos(math.radians(LAT0))
SUB_LOITER = 3  # PX4 AUTO sub mode of HOLD


def _wp(north_m: float, east_m: float, hold_s: float = NAN) -> MissionItem:
    return MissionItem(
        latitude_deg=LAT0 + north_m * M_LAT, longitude_deg=LON0 + east_m * M_LON,
        relative_altitude_m=3.0, speed_m_s=3.0, is_fly_through=math.isnan(hold_s),
        gimbal_pitch_deg=NAN, gimbal_yaw_deg=NAN, camera_action=None, loiter_time_s=hold_s,
        camera_photo_interval_s=NAN, acceptance_radius_m=2.0, yaw_deg=NAN,
        camera_photo_distance_m=NAN, vehicle_action=None,
    )  # fmt: skip


@dataclass
class Rig:
    g: Ground
    sitl: Sitl
    state: Path
    mission: Mission
    geofence: Geofence
    raw: MissionRaw
    action: Action
    telemetry: Telemetry

    def north_east(self) -> tuple[float, float]:
        m = self.g.conn.messages["GLOBAL_POSITION_INT"]
        return (m.lat * 1e-7 - LAT0) / M_LAT, (m.lon * 1e-7 - LON0) / M_LON

    def fly_and_land(self) -> None:
        """Arm when the pre-arm checks pass."""
        self.g.ready()
        self.action.arm()  # ACCEPTED (raises otherwise); the mission starts at once: at
        # a high speed-up the 1 Hz HEARTBEAT may come after COM_DISARM_PRFLT of sim time

    def landed_disarmed(self, sim_s: float = 120.0) -> None:
        self.g.until(lambda: not self.g.armed, sim_s, "landing and disarm", wall_min_s=3.0)


@pytest.fixture(scope="module")
def rig(tmp_path_factory: pytest.TempPathFactory, free_udp_port) -> Iterator[Rig]:  # type: ignore[no-untyped-def]
    g = Ground()
    sdk_port = free_udp_port()
    state = tmp_path_factory.mktemp("state")
    links = [f"udpout:127.0.0.1:{sdk_port}", f"udpout:127.0.0.1:{g.port}"]
    cfg = SitlConfig(fly="none", speed="8", state_dir=state, gcs=links)
    with Sitl(cfg) as sitl:
        sdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")
        system = sdk.first_autopilot(30.0)
        assert system is not None
        g.until(lambda: g.hb is not None, 30.0, "HEARTBEAT")
        yield Rig(g, sitl, state, Mission(system), Geofence(system), MissionRaw(system),
                  Action(system), Telemetry(system))  # fmt: skip
    g.close()


def test_mission_ending_in_rtl_completes(rig: Rig) -> None:
    g = rig.g
    rig.mission.set_return_to_launch_after_mission(True)
    # a long hold at the first item: the pause lands there at any speed-up
    rig.mission.upload_mission(MissionPlan([_wp(6.0, 0.0, hold_s=30.0), _wp(6.0, 6.0)]))
    n = len(g.log)
    g.until(lambda: len(g.of("MISSION_CURRENT", n)) > 0, 5.0, "MISSION_CURRENT")
    rig.fly_and_land()
    rig.mission.start_mission()
    g.until(lambda: len(g.of("MISSION_ITEM_REACHED", n)) > 0, 60.0, "first item reached")
    rig.mission.pause_mission()
    g.until(lambda: g.conn.messages["MISSION_CURRENT"].mission_state == M.MISSION_STATE_PAUSED,
            10.0, "PAUSED")  # fmt: skip
    rig.mission.start_mission()
    g.until(lambda: rig.mission.is_mission_finished(), 90.0, "is_mission_finished")
    rig.landed_disarmed()
    states = [m.mission_state for _, m in g.of("MISSION_CURRENT", n)]
    changes = [s for i, s in enumerate(states) if i == 0 or s != states[i - 1]]
    while changes and changes[0] == M.MISSION_STATE_NO_MISSION:  # sent before the upload
        changes.pop(0)
    assert changes == [M.MISSION_STATE_NOT_STARTED, M.MISSION_STATE_ACTIVE,
                       M.MISSION_STATE_PAUSED, M.MISSION_STATE_ACTIVE,
                       M.MISSION_STATE_COMPLETE], changes  # fmt: skip
    total = g.of("MISSION_CURRENT", n)[-1][1].total
    rtl_seq = total - 1  # MAVSDK's RTL item ends the raw list
    assert rtl_seq in [m.seq for _, m in g.of("MISSION_ITEM_REACHED", n)]
    north, east = rig.north_east()
    assert math.hypot(north, east) < 1.5  # home


def test_geofence_round_trip(rig: Rig) -> None:
    def pt(n: float, e: float) -> Point:
        return Point(LAT0 + n * M_LAT, LON0 + e * M_LON)

    square = Polygon([pt(-30, -30), pt(-30, 30), pt(30, 30), pt(30, -30)], FenceType.INCLUSION)
    hole = Circle(pt(10, 10), 4.0, FenceType.EXCLUSION)
    rig.geofence.upload_geofence(GeofenceData([square], [hole]))
    back = rig.geofence.download_geofence()
    assert len(back.polygons) == 1 and len(back.circles) == 1
    assert back.polygons[0].fence_type == FenceType.INCLUSION
    for a, b in zip(square.points, back.polygons[0].points, strict=True):
        assert (a.latitude_deg, a.longitude_deg) == pytest.approx(
            (b.latitude_deg, b.longitude_deg), abs=1e-7)  # fmt: skip
    assert back.circles[0].fence_type == FenceType.EXCLUSION
    assert back.circles[0].radius == pytest.approx(4.0)
    stored = json.loads((rig.state / "fence.json").read_text())
    assert [row["command"] for row in stored["items"]] == [5001] * 4 + [5004]
    rig.geofence.clear_geofence()
    back = rig.geofence.download_geofence()
    assert not back.polygons and not back.circles


def test_inclusion_fence_breach_holds(rig: Rig) -> None:
    g = rig.g
    home = Point(LAT0, LON0)
    rig.geofence.upload_geofence(GeofenceData([], [Circle(home, 8.0, FenceType.INCLUSION)]))
    rig.mission.set_return_to_launch_after_mission(False)
    rig.mission.upload_mission(MissionPlan([_wp(20.0, 0.0)]))
    n = len(g.texts)
    rig.fly_and_land()
    rig.mission.start_mission()
    g.until(lambda: any("geofence" in t for t in g.texts[n:]), 60.0, "the geofence failsafe")
    text = next(t for t in g.texts[n:] if "geofence" in t)
    assert "out of the area" in text and "hold" in text, text
    g.until(lambda: g.sub_mode() == SUB_LOITER, 10.0, "hold", wall_min_s=3.0)
    far = 0.0
    t0 = g.t_s
    while g.t_s - t0 < 3.0:  # held: it stops near where it crossed
        g.pump()
        far = max(far, math.hypot(*rig.north_east()))
    assert 8.0 < far < 12.0, far
    rig.geofence.clear_geofence()
    rig.action.return_to_launch()
    rig.landed_disarmed()


def test_rtl_lands_at_the_nearer_rally_point(rig: Rig) -> None:
    g = rig.g
    rally = RawItem(0, 6, 5100, 0, 1, 0.0, 0.0, 0.0, 0.0, int(round((LAT0 + 14 * M_LAT) * 1e7)),
                    int(round(LON0 * 1e7)), 3.0, 2)  # fmt: skip
    rig.raw.upload_rally_points([rally])
    back = rig.raw.download_rallypoints()
    assert [(r.command, r.x, r.y) for r in back] == [(5100, rally.x, rally.y)]
    rig.mission.upload_mission(MissionPlan([_wp(18.0, 0.0)]))
    rig.fly_and_land()
    rig.mission.start_mission()
    g.until(lambda: rig.mission.is_mission_finished(), 60.0, "the mission flown")
    n = len(g.texts)
    rig.action.return_to_launch()
    rig.landed_disarmed()
    assert "mode rtl" in g.texts[n:] and "mode land" in g.texts[n:], g.texts[n:]
    north, east = rig.north_east()
    assert abs(north - 14.0) < 1.5 and abs(east) < 1.5, (north, east)  # not home (0, 0)
