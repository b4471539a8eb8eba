"""MAV_CMD_INJECT_FAILURE from a pymavlink ground station, against the SITL processes.

As PX4's own failure tests drive a SITL: the failure is asked of the
autopilot, which refuses it unless SYS_FAILURE_EN is 1 and otherwise relays
it to the vehicle process, where the sensor (or motor) fails. What the tests
see is only what any ground station sees: COMMAND_ACK, STATUSTEXT,
SYS_STATUS health bits, HEARTBEAT modes, and the vehicle's true state
(HIL_STATE_QUATERNION, the ground-truth stream). One SITL (``--speed max``)
for the module; the tests run in file order and each sets up what it needs.
Every wait is bounded in autopilot time (``tests/sim_ground.py``).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from sim_ground import Ground, M

from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import Home

HOME = Home()
GPS, BARO, MAG, MOTOR = (M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_UNIT_SENSOR_BARO,
                         M.FAILURE_UNIT_SENSOR_MAG, M.FAILURE_UNIT_SYSTEM_MOTOR)  # fmt: skip
OK, OFF, STUCK = M.FAILURE_TYPE_OK, M.FAILURE_TYPE_OFF, M.FAILURE_TYPE_STUCK
INJECT = M.MAV_CMD_INJECT_FAILURE
CLIMB_MARGIN_M = 0.5  # how far over its height at injection the vehicle may rise (noise, lag)


@pytest.fixture(scope="module")
def ground(free_udp_port) -> Iterator[Ground]:  # type: ignore[no-untyped-def]
    port = free_udp_port()
    g = Ground(port)
    with Sitl(SitlConfig(fly="none", speed="max", gcs=[f"udpout:127.0.0.1:{port}"])):
        try:
            g.wait(g.connected, 5.0, "the autopilot")
            assert g.request_interval(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 10.0) == 0
            yield g
        finally:
            g.close()


def _health(g: Ground, bit: int) -> bool:
    s = g.last.get("SYS_STATUS")
    return s is not None and bool(s.onboard_control_sensors_health & bit)


def _armable(g: Ground) -> bool:
    return _health(g, M.MAV_SYS_STATUS_PREARM_CHECK)


def _offset(north_m: float, east_m: float) -> tuple[float, float]:
    lat = HOME.lat_deg + north_m / 111_120.0
    return lat, HOME.lon_deg + east_m / (111_120.0 * math.cos(math.radians(HOME.lat_deg)))


def test_refused_while_sys_failure_en_is_0(ground: Ground) -> None:
    g = ground
    g.wait(lambda: _armable(g), 30.0, "pre-arm checks passing")
    t0 = g.t_s
    assert g.command(INJECT, GPS, OFF, 0) == M.MAV_RESULT_DENIED  # PX4's default: disabled
    g.wait(lambda: g.said("Failure injection disabled", t0), 1.0, "the reason")
    # nothing failed: fixes keep coming and nothing is said lost
    g.wait(lambda: g.t_s > t0 + 2.0, 3.0, "2 s of flight time")
    assert not g.said("data stopped", t0)
    assert g.last["GPS_RAW_INT"].fix_type == 3 and _health(g, M.MAV_SYS_STATUS_SENSOR_GPS)


def test_what_the_vehicle_does_not_simulate_is_unsupported(ground: Ground) -> None:
    g = ground
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    # the vehicle's own answer, passed on: a gyro failure and "garbage" are not simulated
    assert g.command(INJECT, M.FAILURE_UNIT_SENSOR_GYRO, OFF, 0) == M.MAV_RESULT_UNSUPPORTED
    assert g.command(INJECT, GPS, M.FAILURE_TYPE_GARBAGE, 0) == M.MAV_RESULT_UNSUPPORTED
    assert g.command(INJECT, MOTOR, OFF, 7) == M.MAV_RESULT_DENIED  # no rotor 7


@pytest.mark.parametrize(("unit", "bit", "name"), [
    (BARO, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "baro"),
    (MAG, M.MAV_SYS_STATUS_SENSOR_3D_MAG, "mag"),
])  # fmt: skip
def test_a_sensor_off_on_the_ground_is_reported_and_blocks_arming(
    ground: Ground, unit: int, bit: int, name: str
) -> None:
    g = ground
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    g.wait(lambda: _armable(g) and _health(g, bit), 10.0, "healthy sensors")
    t0 = g.t_s
    assert g.command(INJECT, unit, OFF, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said(f"{name} data stopped", t0), 3.0, f"{name} said stopped")
    g.wait(lambda: not _health(g, bit) and not _armable(g), 3.0, f"{name} health bit clear")
    t1 = g.t_s
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    g.wait(lambda: g.said(f"Preflight Fail: no {name} data", t1), 1.0, "the pre-arm reason")
    assert not g.armed()
    t2 = g.t_s
    assert g.command(INJECT, unit, OK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said(f"{name} data resumed", t2), 3.0, f"{name} resumed")
    g.wait(lambda: _health(g, bit), 3.0, f"{name} healthy again")


def test_gps_off_during_a_mission_lands_without_climbing(ground: Ground) -> None:
    g = ground
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    g.wait(lambda: _armable(g), 10.0, "pre-arm checks passing")
    far = _offset(40.0, 0.0)
    g.upload([(M.MAV_CMD_NAV_TAKEOFF, 0.0, *HOME_LL, 5.0),
              (M.MAV_CMD_NAV_WAYPOINT, 0.0, *far, 5.0),
              (M.MAV_CMD_NAV_LAND, 0.0, *far, 0.0)])  # fmt: skip
    g.reached.clear()
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    # on the way to the waypoint, at the mission's height: the GPS fails
    g.wait(lambda: 0 in g.reached, 20.0, "the takeoff item reached")
    g.wait(lambda: g.last["LOCAL_POSITION_NED"].x > 5.0, 10.0, "5 m flown north")
    t0, h0 = g.t_s, g.truth_alt_m(HOME.alt_m)
    assert h0 > 4.0, h0
    assert g.command(INJECT, GPS, OFF, 0) == M.MAV_RESULT_ACCEPTED
    with g.lock:
        n0 = len(g.truth)
    # the autopilot says why, and lands
    g.wait(lambda: g.said("GPS data stopped", t0), 3.0, "GPS data stopped")
    g.wait(lambda: g.said("Failsafe: GPS lost", t0), 3.0, "the GPS failsafe")
    g.wait(lambda: g.said("mode land", t0), 3.0, "LAND mode")
    g.wait(lambda: not _health(g, M.MAV_SYS_STATUS_SENSOR_GPS)
           and g.last["GPS_RAW_INT"].fix_type == M.GPS_FIX_TYPE_NO_GPS
           and not g.last["ESTIMATOR_STATUS"].flags & M.ESTIMATOR_POS_HORIZ_ABS, 3.0,
           "SYS_STATUS, GPS_RAW_INT and ESTIMATOR_STATUS telling the GPS is gone")  # fmt: skip
    g.wait(lambda: not g.armed(), 30.0, "landed and disarmed")
    with g.lock:
        after = [m.alt * 1e-3 - HOME.alt_m for _, m in g.truth[n0:]]
    assert len(after) > 20 and max(after) <= h0 + CLIMB_MARGIN_M, (h0, max(after))
    assert after[-1] < 0.3, after[-1]  # on the ground (true height)
    said = {text: ts for ts, text in reversed(g.texts) if ts >= t0}
    t_fs = next(ts for text, ts in said.items() if text.startswith("Failsafe: GPS lost"))
    print(
        f"\nGPS off at t={t0:.2f} s, true height {h0:.2f} m: 'GPS data stopped' "
        f"+{said['GPS data stopped'] - t0:.2f} s, land failsafe +{t_fs - t0:.2f} s; highest "
        f"after {max(after):.2f} m; disarmed +{g.t_s - t0:.1f} s"
    )
    # on the ground, the pre-arm checks say why it may not fly again
    t1 = g.t_s
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    g.wait(lambda: g.said("Preflight Fail: no GPS data", t1), 1.0, "the pre-arm reason")
    # the GPS is back: so is the fix
    assert g.command(INJECT, GPS, OK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said("GPS data resumed", t1), 3.0, "GPS resumed")
    g.wait(lambda: _health(g, M.MAV_SYS_STATUS_SENSOR_GPS)
           and g.last["GPS_RAW_INT"].fix_type == 3, 3.0, "a 3D fix again")  # fmt: skip


def test_a_motor_off_brings_the_vehicle_down(ground: Ground) -> None:
    g = ground
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    g.wait(lambda: _armable(g), 15.0, "pre-arm checks passing")
    t_arm = g.t_s
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.truth_alt_m(HOME.alt_m) > 2.0, 10.0, "the takeoff")
    g.wait(lambda: g.said("mode hold", t_arm), 10.0, "hold after the takeoff")
    # holding: the true height stays put for 2 s
    t0 = g.t_s
    g.wait(lambda: g.t_s > t0 + 2.0, 3.0, "2 s of hold")
    with g.lock:
        held = [m.alt * 1e-3 - HOME.alt_m for ts, m in g.truth if ts >= t0]
    assert held and max(held) - min(held) < 0.5, held
    t1 = g.t_s
    assert g.command(INJECT, MOTOR, OFF, 1) == M.MAV_RESULT_ACCEPTED  # rotor 1 gives nothing
    with g.lock:
        n0 = len(g.truth)
    # three rotors cannot hold a quadrotor's attitude: it falls to the ground
    g.wait(lambda: g.truth_alt_m(HOME.alt_m) < 0.3, 5.0, "the fall")
    with g.lock:
        fell = [m for _, m in g.truth[n0:]]
    spin = max(abs(m.yawspeed) + abs(m.rollspeed) + abs(m.pitchspeed) for m in fell)
    assert spin > 1.0, spin  # [rad/s]: it tumbled or spun, it did not descend level
    print(
        f"\nmotor 1 off at t={t1:.2f} s in hold: on the ground +{g.t_s - t1:.2f} s, "
        f"largest |p|+|q|+|r| {spin:.1f} rad/s"
    )
    g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)  # the motors off, whatever the state


HOME_LL = (HOME.lat_deg, HOME.lon_deg)
