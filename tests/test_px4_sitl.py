"""What PX4 users' test scripts expect of a PX4 SITL, against ours: MAVSDK and pymavlink.

One SITL (``--speed max``) for the module, with two ground links: MAVSDK
(the C++ library behind the Python wrapper) on one, a pymavlink station on
the other that also reads the autopilot's clock, so every wait is bounded in
autopilot time (``tests/sim_ground.py``), as PX4's own MAVSDK tester bounds
them. The tests run in file order (the crash of the last one ends the
flight) and each sets up what it needs. What they see is only what any
ground station sees: COMMAND_ACK, STATUSTEXT, SYS_STATUS health bits,
HEARTBEAT modes, and the vehicle's true state (HIL_STATE_QUATERNION).

- ground truth: ``set_rate_ground_truth`` is accepted and ``ground_truth()``
  is the vehicle's true position (on the ground at home: home exactly; in
  the air: the height it flies at), streamed at the rate asked;
- raw GPS: ``raw_gps()`` has the receiver's altitudes and accuracies (the
  MAVLink 2 extensions of GPS_RAW_INT), from the simulated GPS's noise;
- takeoff: ``action.takeoff()`` before ``arm()`` is accepted and flown on
  the arm (PX4's behaviour), and a takeoff the vehicle cannot do is refused
  in the ACK, with nothing done;
- failure injection (pymavlink, as PX4's failure tests): refused unless
  SYS_FAILURE_EN is 1, else relayed to the vehicle process, where the
  sensor or motor fails: baro and mag off on the ground, GPS off during a
  mission (it lands without climbing), a motor off in hold (it falls).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from sim_ground import (
    BARO,
    CLIMB_MARGIN_M,
    GPS_U,
    HOME,
    INJECT,
    MAG,
    MOTOR,
    Ground,
    M,
    arm,
    armable,
    gps_fails_on_a_mission,
    health,
)

from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import NOISE_PRESETS, get_preset

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

OK, OFF = M.FAILURE_TYPE_OK, M.FAILURE_TYPE_OFF
GPS = NOISE_PRESETS["mems"]  # the SITL's default --noise
TAKEOFF_ALT = get_preset("paper").mission.takeoff_alt_m
WAIT_PRFLT = get_preset("paper").safety.disarm_preflight_s  # COM_DISARM_PRFLT


@dataclass
class Rig:
    ground: Ground
    telemetry: Any
    action: Any


@pytest.fixture(scope="module")
def rig(free_udp_port) -> Iterator[Rig]:  # type: ignore[no-untyped-def]
    sdk_port, clock_port = free_udp_port(), free_udp_port()
    g = Ground(clock_port)
    links = [f"udpout:127.0.0.1:{sdk_port}", f"udpout:127.0.0.1:{clock_port}"]
    cfg = SitlConfig(fly="none", speed="max", gcs=links)
    with Sitl(cfg):
        try:
            sdk = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(
                mavsdk.ComponentType.GROUND_STATION))  # fmt: skip
            sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")
            system = sdk.first_autopilot(30.0)
            assert system is not None
            g.wait(g.connected, 5.0, "the autopilot's clock")
            yield Rig(g, Telemetry(system), Action(system))
        finally:
            g.close()


def test_ground_truth_is_the_vehicles_true_position(rig: Rig) -> None:
    g, tel = rig.ground, rig.telemetry
    tel.set_rate_ground_truth(5.0)  # raises unless the autopilot ACCEPTED it
    with g.lock:
        g.truth.clear()
    t0 = g.t_s
    g.wait(lambda: g.t_s > t0 + 4.0, 6.0, "4 s of autopilot time")
    with g.lock:
        stamps = [m.time_usec for ts, m in g.truth if ts > t0 + 0.5]
    # at the rate asked, in sim time: one sample every 0.2 s (the vehicle samples at
    # 10 Hz; a datagram lost on a busy machine only makes one gap longer)
    gaps = sorted(b - a for a, b in zip(stamps, stamps[1:], strict=False))
    assert len(stamps) >= 10 and gaps[0] == gaps[len(gaps) // 2] == 200_000, gaps
    # on the ground at home: MAVSDK's ground truth is home itself (the estimate is not)
    truth = tel.ground_truth()
    assert truth.latitude_deg == pytest.approx(HOME.lat_deg, abs=2e-7)
    assert truth.longitude_deg == pytest.approx(HOME.lon_deg, abs=2e-7)
    assert truth.absolute_altitude_m == pytest.approx(HOME.alt_m, abs=0.01)
    # REQUEST_MESSAGE gets one sample now
    with g.lock:
        n = len(g.truth)
    assert g.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION) == 0
    g.wait(lambda: len(g.truth) > n, 1.0, "the requested HIL_STATE_QUATERNION")


def test_raw_gps_reports_the_receivers_accuracy(rig: Rig) -> None:
    g, tel = rig.ground, rig.telemetry
    tel.set_rate_raw_gps(5.0)
    t0 = g.t_s
    g.wait(lambda: g.t_s > t0 + 1.0, 2.0, "1 s of autopilot time")
    raw = tel.raw_gps()
    # 0.5 m (1 sigma) of vertical noise about the true 488 m
    assert raw.absolute_altitude_m == pytest.approx(HOME.alt_m, abs=5 * GPS.gps_alt_noise_m)
    assert raw.altitude_ellipsoid_m == pytest.approx(raw.absolute_altitude_m, abs=1e-3)
    assert raw.horizontal_uncertainty_m == pytest.approx(GPS.gps_pos_noise_m, abs=1e-3)
    assert raw.vertical_uncertainty_m == pytest.approx(GPS.gps_alt_noise_m, abs=1e-3)
    assert raw.velocity_uncertainty_m_s == pytest.approx(GPS.gps_vel_noise_m_s, abs=1e-3)
    # at rest the track is poorly known: atan2(velocity sigma, the noisy speed it reads)
    gps = g.last["GPS_RAW_INT"]
    speed = gps.vel * 0.01
    expect = math.degrees(math.atan2(GPS.gps_vel_noise_m_s, speed))
    assert gps.hdg_acc * 1e-5 == pytest.approx(expect, abs=0.5)
    assert 10.0 < raw.heading_uncertainty_deg <= 90.0


def test_takeoff_before_arming_is_flown_on_the_arm(rig: Rig) -> None:
    g, tel, action = rig.ground, rig.telemetry, rig.action
    tel.set_rate_ground_truth(10.0)
    g.wait(lambda: "SYS_STATUS" in g.last and g.last["SYS_STATUS"].onboard_control_sensors_health
           & M.MAV_SYS_STATUS_PREARM_CHECK, 30.0, "pre-arm checks passing")  # fmt: skip
    action.takeoff()  # ACCEPTED, as PX4: the takeoff mode is chosen on the ground
    g.wait(lambda: FlightMode(int(tel.flight_mode())) is FlightMode.TAKEOFF, 2.0, "TAKEOFF")
    t0 = g.t_s
    g.wait(lambda: g.t_s > t0 + 1.0, 2.0, "1 s disarmed")
    assert not tel.armed() and g.truth_alt_m(HOME.alt_m) < 0.05  # waits for the arm
    action.arm()
    g.wait(lambda: g.truth_alt_m(HOME.alt_m) > TAKEOFF_ALT - 0.3, 10.0, "the climb")
    g.wait(lambda: FlightMode(int(tel.flight_mode())) is FlightMode.HOLD, 10.0, "HOLD")
    # no auto-disarm: it flew at once, and holds past COM_DISARM_PRFLT
    t1 = g.t_s
    g.wait(lambda: g.t_s > t1 + WAIT_PRFLT, WAIT_PRFLT + 2.0, "COM_DISARM_PRFLT")
    assert tel.armed() and tel.in_air()
    assert tel.ground_truth().absolute_altitude_m == pytest.approx(HOME.alt_m + TAKEOFF_ALT,
                                                                   abs=0.3)  # fmt: skip
    # airborne in HOLD: a takeoff is not possible; the ACK says so and nothing changes
    with pytest.raises(ActionError):
        action.takeoff()
    assert FlightMode(int(tel.flight_mode())) is FlightMode.HOLD
    action.land()
    g.wait(lambda: not tel.armed(), 20.0, "landed and disarmed")
    # armed first, then the takeoff: flown at once as well
    g.wait(lambda: g.last["SYS_STATUS"].onboard_control_sensors_health
           & M.MAV_SYS_STATUS_PREARM_CHECK, 10.0, "pre-arm checks passing")  # fmt: skip
    action.arm()
    action.takeoff()
    g.wait(lambda: g.truth_alt_m(HOME.alt_m) > TAKEOFF_ALT - 0.3, 10.0, "the second climb")
    action.land()
    g.wait(lambda: not tel.armed(), 20.0, "landed and disarmed")


# -- failure injection (pymavlink) ----------------------------------------------------------
def _failures(rig: Rig) -> Ground:
    """The pymavlink station, with ground truth at 10 Hz to watch the vehicle by."""
    g = rig.ground
    assert g.request_interval(M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION, 10.0) == 0
    return g


def test_refused_while_sys_failure_en_is_0(rig: Rig) -> None:
    g = _failures(rig)
    g.wait(lambda: armable(g), 30.0, "pre-arm checks passing")
    t0 = g.t_s
    assert g.command(INJECT, GPS_U, OFF, 0) == M.MAV_RESULT_DENIED  # PX4's default: disabled
    g.wait(lambda: g.said("Failure injection disabled", t0), 1.0, "the reason")
    # nothing failed: fixes keep coming and nothing is said lost
    g.wait(lambda: g.t_s > t0 + 2.0, 3.0, "2 s of sim time")
    assert not g.said("data stopped", t0)
    assert g.last["GPS_RAW_INT"].fix_type == 3 and health(g, M.MAV_SYS_STATUS_SENSOR_GPS)


def test_what_the_vehicle_does_not_simulate_is_unsupported(rig: Rig) -> None:
    g = _failures(rig)
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    # the vehicle's own answer, passed on: a gyro failure and "garbage" are not simulated
    assert g.command(INJECT, M.FAILURE_UNIT_SENSOR_GYRO, OFF, 0) == M.MAV_RESULT_UNSUPPORTED
    assert g.command(INJECT, GPS_U, M.FAILURE_TYPE_GARBAGE, 0) == M.MAV_RESULT_UNSUPPORTED
    assert g.command(INJECT, MOTOR, OFF, 7) == M.MAV_RESULT_DENIED  # no rotor 7


@pytest.mark.parametrize(("unit", "bit", "name"), [
    (BARO, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, "baro"),
    (MAG, M.MAV_SYS_STATUS_SENSOR_3D_MAG, "mag"),
])  # fmt: skip
def test_a_sensor_off_on_the_ground_is_reported_and_blocks_arming(
    rig: Rig, unit: int, bit: int, name: str
) -> None:
    g = _failures(rig)
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    g.wait(lambda: armable(g) and health(g, bit), 10.0, "healthy sensors")
    t0 = g.t_s
    assert g.command(INJECT, unit, OFF, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said(f"{name} data stopped", t0), 3.0, f"{name} said stopped")
    g.wait(lambda: not health(g, bit) and not armable(g), 3.0, f"{name} health bit clear")
    t1 = g.t_s
    assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
    g.wait(lambda: g.said(f"Preflight Fail: no {name} data", t1), 1.0, "the pre-arm reason")
    assert not g.armed()
    t2 = g.t_s
    assert g.command(INJECT, unit, OK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said(f"{name} data resumed", t2), 3.0, f"{name} resumed")
    g.wait(lambda: health(g, bit), 3.0, f"{name} healthy again")


def test_gps_off_during_a_mission_lands_without_climbing(rig: Rig) -> None:
    g = _failures(rig)
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    g.wait(lambda: armable(g), 10.0, "pre-arm checks passing")
    # on the way to the waypoint, at the mission's height: the GPS fails
    t0, h0, n0 = gps_fails_on_a_mission(g, OFF, 10.0)
    # the autopilot says why, and lands
    g.wait(lambda: g.said("GPS data stopped", t0), 3.0, "GPS data stopped")
    g.wait(lambda: g.said("Failsafe: GPS lost", t0), 3.0, "the GPS failsafe")
    g.wait(lambda: g.said("mode land", t0), 3.0, "LAND mode")
    g.wait(lambda: not health(g, M.MAV_SYS_STATUS_SENSOR_GPS)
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
    assert g.command(INJECT, GPS_U, OK, 0) == M.MAV_RESULT_ACCEPTED
    g.wait(lambda: g.said("GPS data resumed", t1), 3.0, "GPS resumed")
    g.wait(lambda: health(g, M.MAV_SYS_STATUS_SENSOR_GPS)
           and g.last["GPS_RAW_INT"].fix_type == 3, 3.0, "a 3D fix again")  # fmt: skip


def test_a_motor_off_brings_the_vehicle_down(rig: Rig) -> None:
    g = _failures(rig)
    g.set_param("SYS_FAILURE_EN", 1, integer=True)
    t_arm = g.t_s
    arm(g, 15.0)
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
