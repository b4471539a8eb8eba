"""LAND asked on a mission leg at speed, against the SITL: the vehicle brakes, then lands
(autopilot/flight/brake.py).

Before the brake, LAND began at rest where the vehicle was: asked at 3.7 m/s, the
Euler law tilted the vehicle 37 degrees, it then swung back and forth at up to 2.6 m/s
on the way down and touched down tilted 11.6 degrees (the ground keeps the attitude it
touches with). With the brake: 22.8 degrees, 0.75 m/s, 2.5 degrees. Ground truth
(HIL_STATE_QUATERNION) says how it flew.
"""

from __future__ import annotations

import math

from sim_ground import HOME, Ground, M, arm, offset

from gcs.sitl import Sitl, SitlConfig


def _tilt_deg(q: list[float]) -> float:
    """Angle [deg] between the body's down axis and the world's (quaternion w x y z)."""
    w, x, y, z = q
    return math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y)))))


def test_land_asked_at_speed_brakes_then_lands_level(udp_port: int) -> None:
    g = Ground(udp_port)
    with Sitl(SitlConfig(fly="none", speed="8", gcs=[f"udpout:127.0.0.1:{udp_port}"])):
        try:
            g.wait(g.connected, 30.0, "the autopilot's clock")
            assert g.request_interval(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 20.0) == 0
            far = offset(40.0)
            g.upload([(M.MAV_CMD_NAV_TAKEOFF, 0.0, HOME.lat_deg, HOME.lon_deg, 5.0),
                      (M.MAV_CMD_NAV_WAYPOINT, 0.0, *far, 5.0),
                      (M.MAV_CMD_NAV_LAND, 0.0, *far, 0.0)])  # fmt: skip
            arm(g, 30.0)
            assert g.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
            g.wait(lambda: g.last["LOCAL_POSITION_NED"].x > 5.0, 30.0, "5 m flown north")
            with g.lock:
                n0, speed = len(g.truth), g.truth[-1][1].vx * 1e-2
            assert speed > 3.0, speed  # [m/s] north, true
            assert g.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
            g.wait(lambda: not g.armed(), 40.0, "landed and disarmed")
            with g.lock:
                flown = g.truth[n0:]
        finally:
            g.close()
    tilts = [_tilt_deg(m.attitude_quaternion) for _, m in flown]
    north = [(t, m.vx * 1e-2) for t, m in flown]
    t_land = flown[0][0]
    after = max(abs(v) for t, v in north if t > t_land + 3.0)  # [m/s] once the brake is over
    print(f"\nLAND at {speed:.2f} m/s: tilt at most {max(tilts):.1f} deg, "
          f"then at most {after:.2f} m/s N or S, touchdown tilt {tilts[-1]:.1f} deg")  # fmt: skip
    assert max(tilts) < 30.0, max(tilts)  # [deg] no step of the whole velocity (37 before)
    assert after < 1.5, after  # it swung at up to 2.6 m/s before
    assert tilts[-1] < 6.0, tilts[-1]  # it sets down about level (11.6 before)
