"""Failure injection, ground truth and raw GPS without sockets: the vehicle core on a fake
clock, the autopilot's relay, and the readers of HIL messages (Hypothesis)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.link.failure import REPLY_WALL_S, FailureRelay
from autopilot.link.gps import RawGps
from autopilot.link.truth import GroundTruth
from mavcontract.hil import LOCKSTEP_FLAG, VEHICLE_COMPONENT_ID
from mavcontract.presets import NOISE_PRESETS
from mavcontract.udp import mavlink as M
from sim.failures import Failures
from sim.hil import ServeOptions, VehicleCore
from sim.sensors import Reading

AP = M.MAVLink(None, srcSystem=1, srcComponent=1)
GCS = M.MAVLink(None, srcSystem=255, srcComponent=190)
RX = M.MAVLink(None)
STEP_US = 10_000
GPS_U, BARO_U, MOTOR_U = (M.FAILURE_UNIT_SENSOR_GPS, M.FAILURE_UNIT_SENSOR_BARO,
                          M.FAILURE_UNIT_SYSTEM_MOTOR)  # fmt: skip


def _wire(msg: Any, mav: Any = AP) -> Any:
    return RX.decode(bytearray(msg.pack(mav)))


def _inject(unit: int, kind: int, instance: int = 0) -> Any:
    return _wire(AP.command_long_encode(1, VEHICLE_COMPONENT_ID, M.MAV_CMD_INJECT_FAILURE, 0,
                                        unit, kind, instance, 0, 0, 0, 0))  # fmt: skip


def _steps(core: VehicleCore, n: int, t0: float = 1.0) -> list[list[Any]]:
    """``n`` lockstep steps (each answered with hover-ish thrust); every step's messages."""
    out = []
    msgs = core.receive(_wire(AP.heartbeat_encode(2, 12, 0, 0, 0)), t0) if not core.started \
        else core.tick(t0)  # fmt: skip
    for k in range(n):
        out.append([_wire(m, core.mav) for m in msgs])
        reply = AP.hil_actuator_controls_encode(core.step * STEP_US, [0.5] * 4 + [0.0] * 12,
                                                1 | 128, LOCKSTEP_FLAG)  # fmt: skip
        msgs = core.receive(_wire(reply), t0 + 0.001 * (k + 1))
    return out


def _core() -> VehicleCore:
    return VehicleCore(ServeOptions(speed=math.inf), M.MAVLink(None, srcSystem=1,
                                                               srcComponent=51))  # fmt: skip


def _of(step: list[Any], kind: str) -> list[Any]:
    return [m for m in step if m.get_type() == kind]


def test_gps_off_stuck_and_back_in_what_the_vehicle_sends() -> None:
    core = _core()
    before = _steps(core, 20)
    assert sum(len(_of(s, "HIL_GPS")) for s in before) == 2  # 10 Hz
    [ack] = core.receive(_inject(GPS_U, M.FAILURE_TYPE_OFF), 2.0)
    assert ack.get_type() == "COMMAND_ACK" and ack.result == M.MAV_RESULT_ACCEPTED
    assert (ack.target_system, ack.target_component) == (1, 1)  # to the autopilot
    off = _steps(core, 30, 2.0)[1:]  # (the first was made before the command came)
    assert sum(len(_of(s, "HIL_GPS")) for s in off) == 0
    assert all(_of(s, "HIL_SENSOR") for s in off)  # the rest goes on
    core.receive(_inject(GPS_U, M.FAILURE_TYPE_STUCK), 3.0)
    stuck = [g for s in _steps(core, 40, 3.0)[1:] for g in _of(s, "HIL_GPS")]
    assert len(stuck) >= 3 and len({(g.lat, g.lon, g.alt, g.vn) for g in stuck}) == 1
    assert len({g.time_usec for g in stuck}) == len(stuck)  # new stamps, the same fix
    core.receive(_inject(GPS_U, M.FAILURE_TYPE_OK), 4.0)
    back = [g for s in _steps(core, 40, 4.0)[1:] for g in _of(s, "HIL_GPS")]
    assert len(back) >= 3 and len({(g.lat, g.lon, g.alt) for g in back}) == len(back)  # noisy


def test_baro_off_clears_its_bits_and_a_motor_off_its_thrust() -> None:
    core = _core()
    _steps(core, 5)
    core.receive(_inject(BARO_U, M.FAILURE_TYPE_OFF), 2.0)
    sensors = [m for s in _steps(core, 20, 2.0)[1:] for m in _of(s, "HIL_SENSOR")]
    assert all(m.fields_updated & 0x200 == 0 for m in sensors)
    assert all(m.fields_updated & 0x3F == 0x3F for m in sensors)  # the IMU still reports
    [ack] = core.receive(_inject(MOTOR_U, M.FAILURE_TYPE_OFF, 3), 3.0)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    _steps(core, 2, 3.0)
    assert core.rotors[2] == 0.0 and core.rotors[0] == core.rotors[1] == core.rotors[3] > 0.0


def test_what_is_not_simulated_is_unsupported_and_no_such_instance_denied() -> None:
    f = Failures()
    assert f.command(M.FAILURE_UNIT_SENSOR_GYRO, 1, 0)[0] == M.MAV_RESULT_UNSUPPORTED
    assert f.command(GPS_U, M.FAILURE_TYPE_WRONG, 0)[0] == M.MAV_RESULT_UNSUPPORTED
    assert f.command(MOTOR_U, M.FAILURE_TYPE_STUCK, 1)[0] == M.MAV_RESULT_UNSUPPORTED
    assert f.command(MOTOR_U, M.FAILURE_TYPE_OFF, 5)[0] == M.MAV_RESULT_DENIED
    assert f.command(BARO_U, M.FAILURE_TYPE_OFF, 2)[0] == M.MAV_RESULT_DENIED
    assert not f.active  # none of them changed anything


@settings(max_examples=300, deadline=None)
@given(st.tuples(*[st.floats(allow_nan=True, allow_infinity=True)] * 3),
       st.lists(st.sampled_from(["gps", "baro", "mag", "imu"]), max_size=6))  # fmt: skip
def test_any_failure_command_is_answered_and_readings_keep_their_shape(
    params: tuple[float, float, float], kinds: list[str]
) -> None:
    f = Failures()
    result, text = f.command(*params)
    assert result in (M.MAV_RESULT_ACCEPTED, M.MAV_RESULT_UNSUPPORTED, M.MAV_RESULT_DENIED)
    assert text
    readings = [Reading(k, 0.1 * i, np.full(3, float(i))) for i, k in enumerate(kinds)]
    out = f.readings(readings)
    assert all(r.z.shape == (3,) for r in out)
    off = sum(1 for r in readings if f.sensors.get(r.kind) == "off")
    assert len(out) == len(readings) - off
    rotors = f.rotors(np.full(4, 5.0))
    assert rotors.shape == (4,) and set(rotors.tolist()) <= {0.0, 5.0}


# -- the autopilot's relay ----------------------------------------------------------------
def _gcs_inject(unit: int, kind: int) -> Any:
    return _wire(GCS.command_long_encode(1, 1, M.MAV_CMD_INJECT_FAILURE, 0, unit, kind, 0,
                                         0, 0, 0, 0), GCS)  # fmt: skip


def test_the_relay_refuses_when_disabled_and_passes_the_vehicles_answer_on() -> None:
    relay = FailureRelay("sim", 1)
    out, texts = relay.request(_gcs_inject(GPS_U, 1), "peer", False, 0.0)
    [(dest, ack)] = out
    assert dest == "peer" and ack.result == M.MAV_RESULT_DENIED and "SYS_FAILURE_EN" in texts[0][0]
    out, texts = relay.request(_gcs_inject(GPS_U, 1), "peer", True, 0.0)
    [(dest, fwd)] = out
    assert dest == "sim" and texts == [] and fwd.target_component == VEHICLE_COMPONENT_ID
    assert (fwd.command, fwd.param1, fwd.param2) == (M.MAV_CMD_INJECT_FAILURE, GPS_U, 1)
    vehicle_ack = _wire(AP.command_ack_encode(M.MAV_CMD_INJECT_FAILURE,
                                              M.MAV_RESULT_UNSUPPORTED, 0, 0, 1, 1))  # fmt: skip
    [(dest, ack)] = relay.on_vehicle_ack(vehicle_ack)
    assert dest == "peer" and ack.result == M.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (255, 190)
    # no answer from the vehicle: FAILED once the wait is over, not before
    relay.request(_gcs_inject(BARO_U, 1), "peer", True, 10.0)
    assert relay.tick(10.0 + 0.5 * REPLY_WALL_S) == []
    [(dest, ack)] = relay.tick(10.0 + REPLY_WALL_S)
    assert ack.result == M.MAV_RESULT_FAILED and relay.next_wake() == math.inf


# -- readers of the vehicle's HIL messages --------------------------------------------------
int32 = st.integers(-(2**31), 2**31 - 1)
uint16 = st.integers(0, 65535)


@settings(max_examples=300, deadline=None)
@given(int32, int32, int32, uint16, uint16, uint16, st.integers(-32768, 32767),
       st.integers(-32768, 32767), st.integers(0, 255), st.integers(0, 6))  # fmt: skip
def test_raw_gps_of_any_hil_gps_packs_with_its_accuracy(
    lat: int, lon: int, alt: int, eph: int, epv: int, vel: int, vn: int, ve: int, sats: int,
    fix: int,
) -> None:  # fmt: skip
    noise = NOISE_PRESETS["mems"]
    hil = _wire(AP.hil_gps_encode(123, fix, lat, lon, alt, eph, epv, vel, vn, ve, 0, 65535, sats))
    raw = RawGps(noise)
    assert raw.message(3) == []  # nothing before the first fix
    raw.latest = hil
    [m] = raw.message(fix)
    back = _wire(m)
    assert (back.lat, back.lon, back.alt, back.alt_ellipsoid) == (lat, lon, alt, alt)
    assert back.h_acc == round(noise.gps_pos_noise_m * 1000)
    assert back.v_acc == round(noise.gps_alt_noise_m * 1000)
    assert back.vel_acc == round(noise.gps_vel_noise_m_s * 1000)
    assert 0 <= back.cog < 36000 and 0 <= back.hdg_acc <= 90 * 10**5
    assert back.satellites_visible == (sats if fix > 0 else 0)


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**63), st.lists(st.floats(-1, 1), min_size=4, max_size=4), int32, int32,
       int32, st.integers(-32768, 32767))  # fmt: skip
def test_ground_truth_is_forwarded_field_for_field_once(
    t_us: int, q: list[float], lat: int, lon: int, alt: int, vx: int
) -> None:
    truth = GroundTruth()
    assert truth.stream() == [] and truth.request() == []
    sent = _wire(AP.hil_state_quaternion_encode(t_us, q, 0.1, 0.2, 0.3, lat, lon, alt, vx, 0, 0,
                                                0, 0, 0, 0, 0))  # fmt: skip
    truth.latest = sent
    [m] = truth.stream()
    back = _wire(m)
    assert back.get_payload() == sent.get_payload()  # the payload as the vehicle sent it
    assert truth.stream() == []  # a sample goes once
    assert len(truth.request()) == 1  # ... unless asked for
