"""Stuck sensors in flight, against the SITL: GPS, baro and mag frozen by MAV_CMD_INJECT_FAILURE.

One SITL (``--speed 8``) for each test and one pymavlink ground station
(``tests/sim_ground.py``: every wait bounded in autopilot time). A stuck
sensor keeps sending its reading of the moment of injection, with new time
stamps (:mod:`sim.failures`). The autopilot finds it when the reading stays
the same while the vehicle moves (:mod:`autopilot.estimation.stuck`), says
so, stops fusing it and treats it as silent, as PX4 treats a failed sensor:

- GPS stuck during a mission: "GPS stuck", then the GPS-loss failsafe: the
  vehicle lands where it is on baro height, without climbing, and disarms;
- baro stuck in a climb: "baro stuck", the height comes from GPS alone and
  the climb goes on to the height asked; the landing disarms;
- mag stuck before a turn: "mag stuck", the heading comes from the gyros
  and GPS; the turn is flown to the heading asked.

After each landing the pre-arm checks say why ("Preflight Fail: GPS
stuck"), and a restored sensor is taken back ("... data resumed").
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from sim_ground import (
    BARO,
    CLIMB_MARGIN_M,
    GPS_U,
    HOME,
    INJECT,
    MAG,
    Ground,
    M,
    arm,
    gps_fails_on_a_mission,
    health,
)

from gcs.sitl import Sitl, SitlConfig

OK, STUCK = M.FAILURE_TYPE_OK, M.FAILURE_TYPE_STUCK
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


@pytest.fixture
def g(udp_port: int) -> Iterator[Ground]:
    """A SITL of its own for each test, at 8x, and a ground station on it.

    Its own: a test must not start from the estimator another test's failure left
    behind. A GPS stuck on a mission, its landing on baro and the GPS restored
    leave the next takeoff's GPS test ratios at 1-2.5 for several seconds (the
    baro test's climb then ended in the estimator failsafe at 8x). 8x, not max:
    the ground's own delay between two commands is sim time the vehicle flies
    (0.6 s of a loaded machine is 5 s at 8x, over 20 s at max), and a mag frozen
    in the hover fails the estimator's innovation test after about 23 s."""
    ground = Ground(udp_port)
    with Sitl(SitlConfig(fly="none", speed="8", gcs=[f"udpout:127.0.0.1:{udp_port}"])):
        try:
            ground.wait(ground.connected, 30.0, "the autopilot's clock")
            assert ground.request_interval(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 10.0) == 0
            ground.set_param("SYS_FAILURE_EN", 1, integer=True)
            yield ground
        finally:
            ground.close()


def _since(g: Ground, t0: float) -> list[str]:
    """What the autopilot said from sim time ``t0`` [s] on, each with its time."""
    return [f"{ts:.2f} {text}" for ts, text in g.texts if ts >= t0]


def _heights(g: Ground, since: int) -> list[float]:
    with g.lock:
        return [m.alt * 1e-3 - HOME.alt_m for _, m in g.truth[since:]]


def _true_yaw(g: Ground) -> float:
    """Heading [rad] of the last ground-truth sample (its quaternion, w x y z)."""
    with g.lock:
        w, x, y, z = g.truth[-1][1].attitude_quaternion
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def _after_landing(g: Ground, unit: int, name: str, bit: int) -> None:
    """On the ground: the pre-arm checks name the stuck sensor; restored, it is back."""
    t1 = g.t_s
    assert g.command(ARM, 1) == M.MAV_RESULT_DENIED
    g.wait(lambda: g.said(f"Preflight Fail: {name} stuck", t1), 1.0, "the pre-arm reason")
    assert g.command(INJECT, unit, OK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said(f"{name} data resumed", t1), 3.0, f"{name} resumed")
    g.wait(lambda: health(g, bit), 3.0, f"{name} healthy again")


def test_gps_stuck_during_a_mission_lands_and_disarms(g: Ground) -> None:
    t0, h0, n0 = gps_fails_on_a_mission(g, STUCK, 30.0)
    # the fixes keep coming, frozen: the autopilot finds it, says why and lands
    g.wait(lambda: g.said("GPS stuck", t0), 5.0, "GPS stuck")
    g.wait(lambda: g.said("Failsafe: GPS lost", t0), 3.0, "the GPS failsafe")
    g.wait(lambda: g.said("mode land", t0), 3.0, "LAND mode")
    g.wait(lambda: not health(g, M.MAV_SYS_STATUS_SENSOR_GPS)
           and not g.last["ESTIMATOR_STATUS"].flags & M.ESTIMATOR_POS_HORIZ_ABS, 3.0,
           "SYS_STATUS and ESTIMATOR_STATUS telling the GPS is not used")  # fmt: skip
    g.wait(lambda: not g.armed(), 40.0, "landed and disarmed")
    after = _heights(g, n0)
    assert len(after) > 20 and max(after) <= h0 + CLIMB_MARGIN_M, (h0, max(after))
    assert after[-1] < 0.3, after[-1]  # on the ground (true height)
    said = {text: ts for ts, text in reversed(g.texts) if ts >= t0}
    stuck = next(text for text in said if text.startswith("GPS stuck"))
    t_fs = next(ts for text, ts in said.items() if text.startswith("Failsafe: GPS lost"))
    print(
        f"\nGPS stuck at t={t0:.2f} s, true height {h0:.2f} m: '{stuck}' "
        f"+{said[stuck] - t0:.2f} s, land failsafe +{t_fs - t0:.2f} s; highest after "
        f"{max(after):.2f} m; disarmed +{g.t_s - t0:.1f} s, true height {after[-1]:.2f} m"
    )
    _after_landing(g, GPS_U, "GPS", M.MAV_SYS_STATUS_SENSOR_GPS)


def _take_off_and_hold(g: Ground) -> float:
    """Armed, taken off and holding: the sim time [s] the hold began."""
    t_arm = g.t_s
    arm(g, 30.0)
    assert g.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said("mode hold", t_arm), 20.0, "hold after the takeoff")
    return g.t_s


def _inject_at_rest(g: Ground, unit: int) -> float:
    """The sensor stuck while holding, then 1.5 s more of hold (its frozen value is
    consistent with a vehicle at rest: nothing to find yet). The sim time of injection."""
    t0 = g.t_s
    assert g.command(INJECT, unit, STUCK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.t_s > t0 + 1.5, 3.0, "1.5 s of hold")
    assert not g.said("stuck", t0)
    return t0


def _land(g: Ground, within_s: float) -> None:
    assert g.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: not g.armed(), within_s, "landed and disarmed")
    assert g.truth_alt_m(HOME.alt_m) < 0.3


def test_baro_stuck_in_a_climb_flies_on_gps_height(g: Ground) -> None:
    _take_off_and_hold(g)
    h_hold = g.truth_alt_m(HOME.alt_m)
    t0 = _inject_at_rest(g, BARO)
    # climb 4 m: the frozen baro says the vehicle stays, GPS and the IMU that it climbs
    target = h_hold + 4.0
    assert g.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan, math.nan, math.nan,
                     HOME.alt_m + target) == M.MAV_RESULT_ACCEPTED  # fmt: skip
    g.wait(lambda: g.said("baro stuck", t0), 5.0, "baro stuck")
    g.wait(lambda: g.said("baro data stopped", t0), 2.0, "baro data stopped")
    g.wait(lambda: not health(g, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE), 2.0,
           "the baro health bit clear")  # fmt: skip
    # no failsafe: the height comes from GPS (PX4's height fallback) and the climb goes on
    t1 = g.t_s
    g.wait(lambda: g.t_s > t1 + 6.0, 8.0, "6 s more")
    assert not g.said("Failsafe", t0) and g.armed(), _since(g, t0)
    reached = g.truth_alt_m(HOME.alt_m)
    assert abs(reached - target) < 1.0, (reached, target)
    stuck = next(text for ts, text in g.texts if ts >= t0 and text.startswith("baro stuck"))
    t_land = g.t_s
    _land(g, 30.0)
    print(
        f"\nbaro stuck at t={t0:.2f} s holding at {h_hold:.2f} m: '{stuck}'; "
        f"climbed to {reached:.2f} m (asked {target:.2f}); disarmed "
        f"+{g.t_s - t_land:.1f} s after LAND"
    )
    _after_landing(g, BARO, "baro", M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)


def test_mag_stuck_in_a_turn_flies_on_the_gyros(g: Ground) -> None:
    _take_off_and_hold(g)
    t0 = _inject_at_rest(g, MAG)
    # turn 90 degrees on the spot: the frozen mag says the heading stays
    yaw0 = _true_yaw(g)
    target = math.remainder(yaw0 + math.pi / 2.0, 2.0 * math.pi)
    result = g.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, target, math.nan, math.nan, math.nan)
    # (refused while a failsafe holds a safer mode: what the autopilot said tells which)
    assert result == M.MAV_RESULT_ACCEPTED, _since(g, t0 - 5.0)
    g.wait(lambda: g.said("mag stuck", t0), 5.0, "mag stuck")
    g.wait(lambda: g.said("mag data stopped", t0), 2.0, "mag data stopped")
    g.wait(lambda: not health(g, M.MAV_SYS_STATUS_SENSOR_3D_MAG), 2.0, "the mag health bit")
    t1 = g.t_s
    g.wait(lambda: g.t_s > t1 + 4.0, 6.0, "4 s more")
    assert not g.said("Failsafe", t0) and g.armed(), _since(g, t0)
    off = math.degrees(abs(math.remainder(_true_yaw(g) - target, 2.0 * math.pi)))
    assert off < 10.0, off  # [deg] the heading asked, on the gyros
    stuck = next(text for ts, text in g.texts if ts >= t0 and text.startswith("mag stuck"))
    t_land = g.t_s
    _land(g, 30.0)
    print(
        f"\nmag stuck at t={t0:.2f} s: '{stuck}'; turned 90 deg, true heading "
        f"{off:.1f} deg off the one asked; disarmed +{g.t_s - t_land:.1f} s after LAND"
    )
    _after_landing(g, MAG, "mag", M.MAV_SYS_STATUS_SENSOR_3D_MAG)
