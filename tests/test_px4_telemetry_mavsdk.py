"""What a MAVSDK script expects of a PX4 SITL: ground truth, raw GPS accuracy, takeoff.

One SITL (``--speed max``) with two ground links: MAVSDK (the C++ library
behind the Python wrapper) on one, a pymavlink station on the other that
reads the autopilot's clock, so every wait is bounded in autopilot time
(``tests/sim_ground.py``), as PX4's own MAVSDK tester bounds them.

- ground truth: ``set_rate_ground_truth`` is accepted and ``ground_truth()``
  is the vehicle's true position (on the ground at home: home exactly; in
  the air: the height it flies at), streamed at the rate asked;
- raw GPS: ``raw_gps()`` has the receiver's altitudes and accuracies (the
  MAVLink 2 extensions of GPS_RAW_INT), from the simulated GPS's noise;
- takeoff: ``action.takeoff()`` before ``arm()`` is accepted and flown on
  the arm (PX4's behaviour), and a takeoff the vehicle cannot do is refused
  in the ACK, with nothing done.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import pytest
from sim_ground import Ground, M

from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import NOISE_PRESETS, Home, get_preset

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action, ActionError  # noqa: E402
from mavsdk.plugins.telemetry import FlightMode, Telemetry  # noqa: E402

HOME = Home()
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
    # at the rate asked: 5 Hz of sim time (the pymavlink link shares the stream)
    span_s = (stamps[-1] - stamps[0]) * 1e-6
    assert len(stamps) >= 10 and (len(stamps) - 1) / span_s == pytest.approx(5.0, rel=0.15)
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
