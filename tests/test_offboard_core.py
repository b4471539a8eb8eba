"""OFFBOARD and Go to without sockets: the setpoint and DO_REPOSITION readers (table
cases as MAVSDK and QGC send them, and Hypothesis over every field), the stream's
2 Hz rule, the reference built from setpoints, P estimated from their history."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.rotation import euler_to_quat
from autopilot.control.types import State
from autopilot.core import Autopilot
from autopilot.flight.goto import GotoPlan
from autopilot.flight.manager import FlightManager
from autopilot.flight.modes import Mode, Request
from autopilot.flight.offboard import (
    CARROT_XY_M,
    MAX_GAP_S,
    OffboardPlan,
    Setpoint,
    SetpointStream,
)
from autopilot.flight.offboard_index import STATIC_AFTER_S, SetpointIndex
from autopilot.link.offboard import decode_setpoint, reposition_target
from autopilot.supervisor import Variant
from mavcontract.geodesy import ned_to_geodetic
from mavcontract.presets import NOISE_PRESETS, Home, get_preset
from mavcontract.udp import mavlink as M

HOME = Home()
PRESET = get_preset("paper")
G = PRESET.vehicle.gravity_m_s2
TS = PRESET.sim.ts_s
# MAVSDK's type_masks (offboard_impl.cpp): position+yaw, velocity+yaw, both, all three
POS, VEL, POS_VEL, POS_VEL_ACC = 0b100111111000, 0b100111000111, 0b100111000000, 0b100000000000


def _local(mask: int, frame: int = M.MAV_FRAME_LOCAL_NED, **kw: float) -> Any:
    f = {k: kw.get(k, 0.0) for k in ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz",
                                     "yaw", "yaw_rate")}  # fmt: skip
    return M.MAVLink_set_position_target_local_ned_message(0, 1, 1, frame, mask, **f)


def _global(mask: int, frame: int, lat: float, lon: float, alt: float) -> Any:
    return M.MAVLink_set_position_target_global_int_message(
        0, 1, 1, frame, mask, round(lat * 1e7), round(lon * 1e7), alt, 0, 0, 0, 0, 0, 0, 0, 0
    )


def _state(x: Any = (0.0, 0.0, -5.0), yaw: float = 0.0) -> State:
    return State.of(x, (0.0, 0.0, 0.0), euler_to_quat(0.0, 0.0, yaw), (0.0, 0.0, 0.0))


# -- reading setpoints ----------------------------------------------------------------
def test_mavsdk_masks_give_what_was_asked_and_nan_for_the_rest() -> None:
    sp = decode_setpoint(_local(POS, x=1, y=2, z=-3, yaw=0.5, vx=9), HOME, None)
    assert isinstance(sp, Setpoint)
    assert sp.position.tolist() == [1, 2, -3] and np.isnan(sp.velocity).all()
    assert np.isnan(sp.acceleration).all() and sp.yaw == 0.5 and math.isnan(sp.yaw_rate)
    sp = decode_setpoint(_local(VEL, x=9, vx=1, vy=-2), HOME, None)
    assert isinstance(sp, Setpoint) and np.isnan(sp.position).all()
    assert sp.velocity.tolist() == [1, -2, 0]
    sp = decode_setpoint(_local(POS_VEL_ACC, x=1, vx=2, afx=3, yaw_rate=7), HOME, None)
    assert isinstance(sp, Setpoint) and (sp.position[0], sp.velocity[0], sp.acceleration[0]) == (
        1, 2, 3)  # fmt: skip
    assert math.isnan(sp.yaw_rate)
    sp = decode_setpoint(_local(POS_VEL, x=1, vx=2, afx=3), HOME, None)
    assert isinstance(sp, Setpoint) and np.isnan(sp.acceleration).all() and sp.velocity[0] == 2
    # one axis ignored: NaN on that axis only (PX4 reads LOCAL_NED per axis)
    sp = decode_setpoint(_local(POS | M.POSITION_TARGET_TYPEMASK_Z_IGNORE, x=1, y=2, z=3),
                         HOME, None)  # fmt: skip
    assert isinstance(sp, Setpoint) and sp.position[:2].tolist() == [1, 2]
    assert math.isnan(sp.position[2])


def test_body_frame_velocity_is_turned_by_the_attitude() -> None:
    q = euler_to_quat(0.0, 0.0, math.pi / 2)  # heading east
    sp = decode_setpoint(_local(VEL, frame=M.MAV_FRAME_BODY_NED, vx=2.0), HOME, q)
    assert isinstance(sp, Setpoint)
    assert sp.velocity == pytest.approx([0.0, 2.0, 0.0], abs=1e-9)  # forward = east
    assert np.isnan(sp.position).all()


def test_global_setpoint_in_both_altitude_frames() -> None:
    lat, lon, _ = ned_to_geodetic(np.array([10.0, -5.0, 0.0]), HOME)
    rel = decode_setpoint(_global(POS, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, lat, lon, 4.0),
                          HOME, None)  # fmt: skip
    amsl = decode_setpoint(_global(POS, M.MAV_FRAME_GLOBAL_INT, lat, lon, HOME.alt_m + 4.0),
                           HOME, None)  # fmt: skip
    assert isinstance(rel, Setpoint) and isinstance(amsl, Setpoint)
    assert rel.position == pytest.approx([10.0, -5.0, -4.0], abs=0.02)
    assert amsl.position == pytest.approx(rel.position, abs=1e-6)


@pytest.mark.parametrize(("msg", "words"), [
    (_local(POS, frame=M.MAV_FRAME_LOCAL_ENU), "coordinate frame 4 unsupported"),
    (_local(0b0000111111111111), "invalid"),
    (_local(0b0000001000111111, afx=1.0), "force not supported"),
    (_global(POS, M.MAV_FRAME_GLOBAL_TERRAIN_ALT_INT, 47.4, 8.5, 3.0), "terrain"),
    (_global(POS, M.MAV_FRAME_LOCAL_NED, 47.4, 8.5, 3.0), "invalid coordinate frame"),
])  # fmt: skip
def test_what_px4_refuses_is_refused_and_said(msg: Any, words: str) -> None:
    why = decode_setpoint(msg, HOME, None)
    assert isinstance(why, str) and words in why


_F = st.floats(width=32)
_LOCAL = st.builds(
    lambda frame, mask, v: _local(mask, frame, **dict(zip(
        ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz", "yaw", "yaw_rate"), v,
        strict=True))),
    st.sampled_from([M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_BODY_NED, M.MAV_FRAME_GLOBAL, 7, 200]),
    st.integers(0, 0xFFFF), st.lists(_F, min_size=11, max_size=11),
)  # fmt: skip


@settings(max_examples=300, deadline=None, derandomize=True)
@given(_LOCAL, st.one_of(st.none(), st.floats(-4.0, 4.0)))
def test_any_local_setpoint_is_read_or_refused_never_raises(msg: Any, yaw: float | None) -> None:
    q = None if yaw is None else euler_to_quat(0.1, -0.2, yaw)
    got = decode_setpoint(msg, HOME, q)
    if isinstance(got, str):
        return
    values = np.concatenate([got.position, got.velocity, got.acceleration,
                             [got.yaw, got.yaw_rate]])  # fmt: skip
    assert not np.isinf(values).any()  # NaN marks "not given"; nothing infinite gets through
    assert np.isfinite(values[:9]).any()  # something to fly
    mask = int(msg.type_mask)
    if msg.coordinate_frame == M.MAV_FRAME_LOCAL_NED:
        for i, bit in enumerate([1, 2, 4, 8, 16, 32, 64, 128, 256, 1024, 2048]):
            if mask & bit:
                assert math.isnan(values[i]), (i, mask)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.integers(-(2**31), 2**31 - 1), st.integers(-(2**31), 2**31 - 1), _F,
       st.sampled_from([0, 3, 5, 6, 1, 11]), st.lists(_F, min_size=7, max_size=7),
       st.booleans())  # fmt: skip
def test_any_reposition_is_a_point_or_a_refusal(x: int, y: int, z: float, frame: int,
                                                 p: list[float], long: bool) -> None:  # fmt: skip
    if long:
        msg = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_REPOSITION, 0, *p)
    else:
        msg = M.MAVLink_command_int_message(1, 1, frame, M.MAV_CMD_DO_REPOSITION, 0, 0, *p[:4],
                                            x, y, z)  # fmt: skip
    got = reposition_target(msg, HOME, np.array([1.0, 2.0, -3.0]))
    if isinstance(got, str):
        return
    point, speed, yaw = got
    assert point.shape == (3,) and np.isfinite(point).all()
    assert yaw is None or math.isfinite(yaw)


def _target(msg: Any, here: np.ndarray) -> tuple[np.ndarray, float, float | None]:
    got = reposition_target(msg, HOME, here)
    assert not isinstance(got, str), got
    return got


def test_reposition_fields_as_px4_reads_them() -> None:
    lat, lon, _ = ned_to_geodetic(np.array([3.0, 4.0, 0.0]), HOME)
    here = np.array([1.0, 1.0, -2.0])
    cint = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
                                         M.MAV_CMD_DO_REPOSITION, 0, 0, 2.5, 1, 0, 0.7,
                                         round(lat * 1e7), round(lon * 1e7), 6.0)  # fmt: skip
    point, speed, yaw = _target(cint, here)
    assert point == pytest.approx([3.0, 4.0, -6.0], abs=0.02) and speed == 2.5 and yaw == 0.7
    # COMMAND_LONG: degrees and AMSL; NaN altitude keeps it, NaN yaw keeps the heading
    clong = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_DO_REPOSITION, 0, -1, 1, 0,
                                           math.nan, lat, lon, math.nan)  # fmt: skip
    point, speed, yaw = _target(clong, here)
    assert point == pytest.approx([3.0, 4.0, -2.0], abs=0.02) and yaw is None
    # INT32_MAX latitude/longitude: stay over here
    unset = M.MAVLink_command_int_message(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION,
                                          0, 0, -1, 1, 0, math.nan, 2**31 - 1, 2**31 - 1,
                                          HOME.alt_m + 9.0)  # fmt: skip
    point, _, _ = _target(unset, here)
    assert point == pytest.approx([1.0, 1.0, -9.0], abs=1e-6)


# -- the stream and its reference -------------------------------------------------------
def test_offboard_needs_a_setpoint_within_the_2_hz_period_and_com_of_loss_t() -> None:
    stream = SetpointStream(loss_s=1.0)
    assert stream.unavailable(0.0) == "no offboard setpoints"
    stream.push(1.0, Setpoint(position=np.zeros(3)))
    assert stream.unavailable(1.0 + MAX_GAP_S) is None
    assert "2 Hz" in (stream.unavailable(1.0 + MAX_GAP_S + 0.01) or "")
    stream.loss_s = 0.2  # a shorter COM_OF_LOSS_T counts too
    assert stream.unavailable(1.3) is not None


def test_reference_follows_the_setpoint_kinds() -> None:
    stream = SetpointStream(loss_s=1.0)
    plan = OffboardPlan(stream, np.array([0.0, 0.0, -5.0]), 0.3, 0.0)
    # position + velocity: extrapolated between samples (a path, not a staircase)
    stream.push(0.0, Setpoint(position=np.array([1.0, 0.0, -5.0]),
                              velocity=np.array([2.0, 0.0, 0.0])))  # fmt: skip
    ref = plan.reference(0.1, _state((1.0, 0.0, -5.0)))
    assert ref.x == pytest.approx([1.2, 0.0, -5.0]) and ref.x_dot == pytest.approx([2, 0, 0])
    assert ref.yaw == pytest.approx(0.3)  # no yaw given: the yaw at entry holds
    # velocity only: the laws see no position error, only the velocity asked
    stream.push(0.2, Setpoint(velocity=np.array([0.0, -1.0, 0.0]), yaw_rate=0.5))
    ref = plan.reference(0.3, _state((7.0, 3.0, -4.0)))
    assert ref.x == pytest.approx([7.0, 3.0, -4.0]) and ref.x_dot == pytest.approx([0, -1, 0])
    assert ref.yaw == pytest.approx(0.3 + 0.5 * 0.2) and ref.yaw_dot == 0.5  # since 0.1 s
    # a far position: the laws see it at most CARROT_XY_M away
    stream.push(0.4, Setpoint(position=np.array([100.0, 0.0, -4.0]), yaw=1.0))
    ref = plan.reference(0.4, _state((0.0, 0.0, -4.0)))
    assert ref.x == pytest.approx([CARROT_XY_M, 0.0, -4.0]) and ref.yaw == 1.0


def _circle(t: float, r: float, w: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([r * c, r * s, -5.0]), np.array([-r * w * s, r * w * c, 0.0]),
            np.array([-r * w * w * c, -r * w * w * s, 0.0]))  # fmt: skip


def _stream(index: SetpointIndex, arrivals: np.ndarray, path_of: Any, kinds: str) -> float:
    """Feed setpoints arriving at ``arrivals`` [s] (path sampled at the same times), one
    control step per TS in between; the mean P over the last second."""
    ps: list[float] = []
    k = 0
    for step in range(int(arrivals[-1] / TS)):
        t = step * TS
        while k < len(arrivals) and arrivals[k] <= t + 1e-9:
            x, v, a = path_of(arrivals[k])
            nan = np.full(3, np.nan)
            sp = Setpoint(x, v if "v" in kinds else nan, a if "a" in kinds else nan)
            index.add(arrivals[k], sp.position, sp.velocity, sp.acceleration, sp.key())
            k += 1
        ps.append(index.step(t))
    return float(np.mean(ps[-int(1.0 / TS) :]))


def test_index_of_a_circle_is_its_centripetal_acceleration_and_jerk() -> None:
    """Given a circle streamed at 5 Hz with velocity and acceleration, arrival times
    jittered by +-20 ms, Then kappa_bar = V^2 / (R g) exactly and j_bar ~ (V^3/R^2/j_lim)^2."""
    prm = PRESET.supervisor
    r, w = 5.0, 1.3  # V = 6.5 m/s, 8.45 m/s^2 sideways, jerk 11 m/s^3
    rng = np.random.default_rng(0)
    arrivals = np.arange(0.0, 6.0, 0.2) + rng.uniform(-0.02, 0.02, 30)
    index = SetpointIndex(prm, TS, G)
    p = _stream(index, np.sort(arrivals), lambda t: _circle(t, r, w), "va")
    kappa_bar = r * w * w / G
    assert index.kappa_bar == pytest.approx(kappa_bar, rel=1e-9)
    j_bar = (r * w**3 / prm.jerk_limit_m_s3) ** 2
    expected = prm.weight_curvature * kappa_bar + prm.weight_jerk * j_bar
    assert p == pytest.approx(expected, rel=0.1)
    assert p > prm.p_th  # this circle is a manoeuvre the supervisor must see


def test_index_of_a_straight_line_stays_zero_even_with_resends() -> None:
    """A straight line at 4 m/s from positions alone at 20 Hz, each setpoint sent twice
    (the second 20 ms later, as a client re-sending its target): no curvature, no jerk."""
    line = lambda t: (np.array([4.0 * t, 0.0, -5.0]), np.zeros(3), np.zeros(3))  # noqa: E731
    index = SetpointIndex(PRESET.supervisor, TS, G)
    ps: list[float] = []
    for step in range(300):
        t = step * TS
        if step % 5 == 0:  # a new setpoint at 20 Hz
            x = line(t)[0]
            index.add(t, x, np.full(3, np.nan), np.full(3, np.nan), x.tobytes())
        if step % 5 == 2:  # the same one again
            index.add(t, x, np.full(3, np.nan), np.full(3, np.nan), x.tobytes())
        ps.append(index.step(t))
    assert max(ps) < 1e-9


# -- Go to ---------------------------------------------------------------------------
def test_goto_plan_ends_on_the_point_with_the_heading_asked() -> None:
    x1 = np.array([10.0, -4.0, -6.0])
    plan = GotoPlan(np.array([0.0, 0.0, -5.0]), np.zeros(3), np.zeros(3), x1, 3.0, 0.0,
                    -math.pi / 2, 5.0, 30.0)  # fmt: skip
    assert plan.duration_s > float(np.linalg.norm(x1 - [0.0, 0.0, -5.0])) / 3.0
    end = plan.at(plan.duration_s + 5.0)
    assert end.x == pytest.approx(x1) and end.x_dot == pytest.approx(np.zeros(3), abs=1e-9)
    assert end.yaw == pytest.approx(-math.pi / 2) and end.yaw_dot == pytest.approx(0.0)
    speeds = [float(np.linalg.norm(plan.at(t).x_dot)) for t in np.linspace(0, plan.duration_s)]
    assert max(speeds) <= 3.0 * 1.05


def test_reposition_holds_at_the_point_and_is_refused_on_the_ground() -> None:
    mgr = FlightManager(2.5, 5.0, 5.0, 30.0)
    state = _state((0.0, 0.0, 0.0))
    assert "not possible in standby" in (mgr.reposition(np.ones(3), -1, None, 0.0, state) or "")
    assert mgr.request(Request.TAKEOFF, 0.0, state) is None
    state = _state((0.0, 0.0, -2.5), yaw=0.4)
    assert mgr.reposition(np.array([5.0, 0.0, -3.0]), -1.0, None, 1.0, state) is None
    assert mgr.mode is Mode.HOLD
    ref, _ = mgr.reference(60.0, state)
    assert ref.x == pytest.approx([5.0, 0.0, -3.0]) and ref.yaw == pytest.approx(0.4)


def test_offboard_request_follows_the_stream() -> None:
    mgr = FlightManager(2.5, 5.0, 5.0, 30.0)
    state = _state()
    mgr.mode = Mode.HOLD
    assert "no offboard setpoints" in (mgr.request(Request.OFFBOARD, 0.0, state) or "")
    mgr.setpoints.push(0.0, Setpoint(position=np.array([1.0, 1.0, -5.0])))
    assert mgr.request(Request.OFFBOARD, 0.1, state) is None and mgr.mode is Mode.OFFBOARD
    ref, _ = mgr.reference(0.2, state)
    assert ref.x == pytest.approx([1.0, 1.0, -5.0])


_AXES = st.lists(st.one_of(st.just(math.nan), st.floats(-3e38, 3e38)), min_size=3, max_size=3)
_SETPOINTS = st.builds(
    lambda p, v, a, yaw, rate: Setpoint(np.array(p), np.array(v), np.array(a), yaw, rate),
    _AXES, _AXES, _AXES,
    st.one_of(st.just(math.nan), st.floats(-10.0, 10.0)),
    st.one_of(st.just(math.nan), st.floats(-10.0, 10.0)),
)  # fmt: skip


@settings(max_examples=200, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.floats(0.0, 0.5), _SETPOINTS), min_size=1, max_size=12))
def test_any_stream_gives_a_bounded_reference_and_a_finite_p(
    stream_of: list[tuple[float, Setpoint]],
) -> None:
    """Whatever a client streams (NaN axes, float32 extremes, bursts, gaps), the laws
    get a finite reference within the carrot of the vehicle, no faster than 20 m/s,
    and P stays finite and >= 0."""
    index = SetpointIndex(PRESET.supervisor, TS, G)
    stream = SetpointStream(index, loss_s=1.0)
    plan = OffboardPlan(stream, np.array([0.0, 0.0, -5.0]), 0.0, 0.0, 20.0, 18.0)
    here = _state((1.0, -2.0, -5.0))
    t = 0.0
    for gap, sp in stream_of:
        t += gap
        stream.push(t, sp)
        for _ in range(3):
            t += TS
            ref = plan.reference(t, here)
            assert np.isfinite(ref.vector).all(), ref.vector
            d = ref.x - here.x
            assert math.hypot(d[0], d[1]) <= CARROT_XY_M + 1e-9 and abs(d[2]) <= 1.5 + 1e-9
            assert np.linalg.norm(ref.x_dot) <= 20.0 + 1e-6
            assert np.linalg.norm(ref.x_ddot) <= 18.0 + 1e-6
            p = index.step(t)
            assert math.isfinite(p) and p >= 0.0


def test_offboard_asked_disarmed_then_armed_as_px4() -> None:
    """PX4 (and ROS 2's offboard example) takes OFFBOARD disarmed while the stream is
    alive, and arms into it; with the stream gone by then it arms on the ground."""
    ap = Autopilot(PRESET, Variant.DUAL, None, NOISE_PRESETS["mems"], auto_arm=False)
    ap.estimate = _state((0.0, 0.0, 0.0))
    assert ap.request(Request.OFFBOARD, 0.0) == "no offboard setpoints"
    assert ap.request(Request.HOLD, 0.0) == "not armed"
    assert ap.request(Request.TAKEOFF, 0.0) is None  # PX4: chosen disarmed, flown once armed
    assert ap.manager is not None
    ap.manager.setpoints.push(0.0, Setpoint(position=np.array([0.0, 0.0, -3.0])))
    assert ap.request(Request.OFFBOARD, 0.1) is None and ap.mode is Mode.OFFBOARD
    assert ap.arm(0.2, require_aligned=False) and ap.mode is Mode.OFFBOARD  # the latest choice
    ap.disarm()
    assert ap.mode is Mode.STANDBY
    assert ap.request(Request.OFFBOARD, 0.3) is None
    assert ap.arm(2.0, require_aligned=False) and ap.mode is Mode.STANDBY  # stream gone
    ap.disarm()
    ap.manager.setpoints.push(2.1, Setpoint(position=np.array([0.0, 0.0, -3.0])))
    assert ap.request(Request.OFFBOARD, 2.1) is None and ap.request(Request.TAKEOFF, 2.1) is None
    assert ap.mode is Mode.TAKEOFF  # chosen last: what the heartbeat shows and arming flies
    assert ap.arm(2.2, require_aligned=False) and ap.mode is Mode.TAKEOFF


@pytest.mark.parametrize("kind", ["position", "velocity"])
def test_a_step_of_the_target_re_sent_is_not_held_as_jerk(kind: str) -> None:
    """Given a target that steps (a new position 5 m on, or 0 -> 2 m/s) and is then
    re-sent unchanged at 20 Hz (as MAVSDK does), P may rise on the step but is back
    to 0 once the path has been static for STATIC_AFTER_S: no switch held by a
    stale jerk."""
    index = SetpointIndex(PRESET.supervisor, TS, G)
    nan = np.full(3, np.nan)

    def send(t: float, value: np.ndarray) -> None:
        x, v = (value, nan) if kind == "position" else (nan, value)
        index.add(t, x, v, nan, np.concatenate([x, v]).tobytes())

    ps = []
    for step in range(300):  # 3 s; the step at 1 s
        t = step * TS
        if step % 5 == 0:
            target = np.array([0.0, 0.0, -5.0]) if kind == "position" else np.zeros(3)
            if t >= 1.0:
                target = target + np.array([5.0, 0.0, 0.0] if kind == "position" else [2.0, 0, 0])
            send(t, target)
        ps.append(index.step(t))
    assert max(ps[:100]) == 0.0  # a static target, re-sent: nothing
    assert max(ps[100:]) > 0.0  # the step is seen...
    settled = 100 + int((STATIC_AFTER_S + 0.3) / TS)  # the window (0.2 s) emptied too
    assert max(ps[settled:]) == 0.0  # ...then gone
