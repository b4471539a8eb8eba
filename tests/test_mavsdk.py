"""MAVSDK (the C++ library behind its Python wrapper) flies a mission on the SITL.

As a MAVSDK script would: connect, read flight mode and health, upload a
mission of 22 items (MAVSDK turns them into 44 raw items, speed changes
included), download it and compare, arm, start it, watch the progress reach
the end, land, and see the vehicle disarm on the ground.
"""

from __future__ import annotations

import math
import time

import pytest

from gcs.sitl import Sitl, SitlConfig

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.mission import Mission, MissionItem, MissionPlan  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

LAT0, LON0 = 47.397742, 8.545594
NAN = math.nan


def _items(n: int) -> list[MissionItem]:
    out = []
    for i in range(n):
        ang = 2 * math.pi * i / n
        lat = LAT0 + 5.0 * math.cos(ang) / 111_120.0
        lon = LON0 + 5.0 * math.sin(ang) / (111_120.0 * math.cos(math.radians(LAT0)))
        out.append(MissionItem(
            latitude_deg=lat, longitude_deg=lon, relative_altitude_m=3.0, speed_m_s=3.0,
            is_fly_through=True, gimbal_pitch_deg=NAN, gimbal_yaw_deg=NAN, camera_action=None,
            loiter_time_s=NAN, camera_photo_interval_s=NAN, acceptance_radius_m=1.0, yaw_deg=NAN,
            camera_photo_distance_m=NAN, vehicle_action=None,
        ))  # fmt: skip
    return out


def _wait(predicate, timeout_s: float) -> bool:  # type: ignore[no-untyped-def]
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if predicate():
            return True
        time.sleep(0.2)
    return False


def test_mavsdk_mission(udp_port: int) -> None:
    port = udp_port
    cfg = SitlConfig(fly="none", speed="4", gcs=[f"udpout:127.0.0.1:{port}"])
    with Sitl(cfg):
        sdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        sdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = sdk.first_autopilot(30.0)
        assert system is not None
        telemetry, action, mission = Telemetry(system), Action(system), Mission(system)
        assert _wait(lambda: telemetry.health().is_armable, 30.0)
        assert telemetry.health_all_ok()
        assert FlightMode(int(telemetry.flight_mode())) is FlightMode.HOLD  # on the ground
        plan = _items(22)
        mission.upload_mission(MissionPlan(plan))
        back = mission.download_mission().mission_items
        assert len(back) == len(plan)
        for a, b in zip(plan, back, strict=True):
            assert a.latitude_deg == pytest.approx(b.latitude_deg, abs=1e-6)
            assert a.longitude_deg == pytest.approx(b.longitude_deg, abs=1e-6)
            assert a.relative_altitude_m == pytest.approx(b.relative_altitude_m, abs=1e-3)
        action.arm()
        assert _wait(telemetry.armed, 10.0)
        mission.start_mission()
        assert _wait(mission.is_mission_finished, 120.0)
        progress = mission.mission_progress()
        assert progress.current == progress.total == 22
        action.land()
        assert _wait(lambda: not telemetry.armed(), 60.0)
        assert not telemetry.in_air()
