"""Mission planning: per-leg slowing, holds, acceptance radii, a speed change in flight;
no overshoot (Hypothesis over random missions), speed kept on a straight line."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from autopilot.control.types import State
from autopilot.flight.manager import FlightManager, MissionStep
from autopilot.flight.modes import Mode, Request
from autopilot.flight.planner import MAX_LEG_M, MissionPlan, PlanError, plan_mission

LIMIT = 4.0  # m/s^2


def _accel(plan, t: np.ndarray) -> np.ndarray:  # type: ignore[no-untyped-def]
    return np.array([np.linalg.norm(plan.at(float(tt)).x_ddot) for tt in t])


def _line_with_a_corner() -> list[np.ndarray]:
    """40 m east in 2 m steps, a sharp corner (point 20), then 40 m north."""
    east = [np.array([0.0, 2.0 * i, -5.0]) for i in range(21)]
    north = [np.array([2.0 * i, 40.0, -5.0]) for i in range(1, 21)]
    return east + north


def test_only_the_legs_that_ask_too_much_are_slowed() -> None:
    pts = _line_with_a_corner()
    plan = plan_mission(pts, [4.0] * (len(pts) - 1), LIMIT)
    t = np.linspace(0.0, plan.duration_s, 4000)
    assert _accel(plan, t).max() <= LIMIT * 1.02  # within the limit everywhere
    runs = plan.slowed()
    assert runs and all(r.factor > 1.01 for r in runs)
    slowed_legs = {k for r in runs for k in range(r.first, r.last + 1)}
    assert 19 in slowed_legs or 20 in slowed_legs  # around the corner (point 20)
    assert plan.leg_factors[10] == pytest.approx(1.0)  # the straight middle of a side is not
    assert max(r.asked_m_s2 for r in runs) > LIMIT
    uniform = plan_mission(pts, [4.0] * (len(pts) - 1), 1e9)
    assert plan.duration_s > uniform.duration_s  # slower, but less than a uniform stretch:
    assert plan.duration_s < uniform.duration_s * plan.slowed_by


def test_a_hold_stops_at_the_waypoint_for_its_time() -> None:
    pts = [np.zeros(3), np.array([10.0, 0.0, 0.0]), np.array([10.0, 10.0, 0.0])]
    plan = plan_mission(pts, [3.0, 3.0], 100.0, holds_s=[0.0, 2.0, 0.0])
    t_hold = plan.times[1]
    for dt in (0.0, 1.0, 1.99):
        ref = plan.at(t_hold + dt)
        np.testing.assert_allclose(ref.x, pts[1], atol=1e-6)
        assert np.linalg.norm(ref.x_dot) < 1e-6
    assert plan.times[2] > t_hold + 2.0
    # continuous through the stop and the restart
    for edge in (t_hold, t_hold + 2.0):
        a, b = plan.at(edge - 1e-4), plan.at(edge + 1e-4)
        assert np.linalg.norm(a.x - b.x) < 1e-3 and np.linalg.norm(a.x_dot - b.x_dot) < 1e-2


def _manager(steps: list[MissionStep]) -> FlightManager:
    mgr = FlightManager(5.0, 3.0, LIMIT)
    mgr.mission = steps
    return mgr


def _state(x: np.ndarray) -> State:
    return State.of(x, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])


def test_an_item_is_reached_only_inside_its_acceptance_radius() -> None:
    steps = [
        MissionStep("waypoint", 1, np.array([0.0, 0.0, -5.0]), accept_m=1.0),
        MissionStep("waypoint", 2, np.array([20.0, 0.0, -5.0]), accept_m=1.0),
        MissionStep("waypoint", 3, np.array([40.0, 0.0, -5.0]), accept_m=1.0),
    ]
    mgr = _manager(steps)
    air = _state(np.array([0.0, 0.0, -5.0]))
    assert mgr.request(Request.MISSION, 0.0, air) is None
    reached, notes = [], []
    stuck = _state(np.array([0.0, 0.0, -5.0]))  # a vehicle that never moves
    t = 0.0
    while mgr.mode is Mode.MISSION and t < 60.0:
        _, rep = mgr.reference(t, stuck)
        reached += rep.reached
        notes += rep.notes
        t += 0.05
    assert reached == [1]  # the first item is where it stands; the others never
    assert any("item 2 missed" in n for n in notes)


def test_change_speed_replans_smoothly_from_the_reference() -> None:
    steps = [MissionStep("waypoint", i, np.array([10.0 * i, 0.0, -5.0])) for i in range(1, 7)]
    mgr = _manager(steps)
    air = _state(np.array([0.0, 0.0, -5.0]))
    assert mgr.request(Request.MISSION, 0.0, air) is None
    t = 6.0
    before, _ = mgr.reference(t, air)
    slow_end = mgr._plan.duration_s  # type: ignore[union-attr]
    assert mgr.change_speed(6.0, t) is None
    after, _ = mgr.reference(t, air)
    np.testing.assert_allclose(after.x, before.x, atol=1e-6)
    np.testing.assert_allclose(after.x_dot, before.x_dot, atol=1e-6)
    assert t + mgr._plan.duration_s < slow_end  # type: ignore[union-attr]  # faster now
    assert mgr.change_speed(float("nan"), t) is not None
    assert mgr.change_speed(500.0, t) is not None


# -- the reference never overshoots or backs away; it keeps its speed on a line ----------

BOX_SLACK_M = 0.5  # the reference may leave a leg's bounding box by at most this


def _check_box_and_limit(
    plan: MissionPlan, pts: np.ndarray, limit: float, jerk: float = math.inf
) -> None:
    """Between given points i and i + 1 (their times) the reference stays in their
    bounding box plus BOX_SLACK_M; everywhere its acceleration (and jerk) is within
    the limit."""
    for i in range(len(pts) - 1):
        t = np.linspace(plan.times[i], plan.times[i + 1], 2000)
        x = plan.sample(t)
        lo = np.minimum(pts[i], pts[i + 1]) - BOX_SLACK_M
        hi = np.maximum(pts[i], pts[i + 1]) + BOX_SLACK_M
        assert (x >= lo).all() and (x <= hi).all(), (
            f"leg {i}: left its box by {max((lo - x).max(), (x - hi).max()):.2f} m"
        )
    t = np.linspace(0.0, plan.duration_s, 20000)
    assert np.linalg.norm(plan.sample(t, 2), axis=1).max() <= limit * 1.02
    assert np.linalg.norm(plan.sample(t, 3), axis=1).max() <= jerk * 1.02


def _check_speed(plan: MissionPlan, pts: np.ndarray, speeds: list[float]) -> None:
    """Between given points i and i + 1 the reference is no faster than leg i's speed."""
    for i in range(len(pts) - 1):
        t = np.linspace(plan.times[i], plan.times[i + 1], 2000)
        fastest = np.linalg.norm(plan.sample(t, 1), axis=1).max()
        assert fastest <= speeds[i] * 1.02, f"leg {i}: {fastest:.2f} m/s, asked {speeds[i]} m/s"


coord = st.floats(-60.0, 60.0, allow_nan=False)
alt = st.floats(-40.0, -1.0, allow_nan=False)
point = st.tuples(coord, coord, alt)
#: a random mission: up to 8 points, a speed per leg [m/s], holds [s] at the inner
#: points, the acceleration [m/s^2] and jerk [m/s^3] limits
MISSIONS = (
    st.lists(point, min_size=2, max_size=8),
    st.lists(st.floats(0.5, 15.0), min_size=7, max_size=7),
    st.lists(st.sampled_from([0.0, 0.0, 0.0, 1.5]), min_size=8, max_size=8),
    st.floats(1.0, 10.0),
    st.sampled_from([math.inf, 30.0, 8.0]),
)


@settings(max_examples=300, deadline=None)
@given(*MISSIONS)
def test_random_missions_stay_in_the_box_within_the_limit(
    points: list[tuple[float, float, float]], speeds: list[float], holds: list[float],
    limit: float, jerk: float,
) -> None:  # fmt: skip
    pts = np.array(points)
    n = len(pts)
    hold = [0.0, *holds[1 : n - 1], 0.0]
    assume(np.linalg.norm(np.diff(pts, axis=0), axis=1).max() > 1e-3)  # two distinct points
    plan = plan_mission(list(pts), speeds[: n - 1], limit, hold, max_jerk_m_s3=jerk)
    _check_box_and_limit(plan, pts, limit, jerk)


def test_takeoff_then_a_far_waypoint_never_backs_away() -> None:
    # the issue-13 mission: climb to 10 m, then 10 m north (the old spline went 7 m south)
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -10.0], [10.0, 0.0, -10.0]])
    plan = plan_mission(list(pts), [1.5, 5.0], 9.3)
    _check_box_and_limit(plan, pts, 9.3)
    t = np.linspace(0.0, plan.duration_s, 2000)
    x = np.array([plan.at(float(tt)).x for tt in t])
    assert x[:, 2].min() >= -10.0 - 1e-6  # never above the waypoint's 10 m
    assert x[:, 0].min() >= -1e-6  # never south of the start


def test_a_straight_line_keeps_its_speed_through_fly_through_waypoints() -> None:
    # from a start at rest, through W1, W2, W3 (20 m apart, fly-through), on to an end point
    speed = 5.0
    mgr = FlightManager(5.0, speed, 9.3, 30.0)  # the vehicle's limits
    mgr.mission = [MissionStep("waypoint", i, np.array([0.0, 20.0 * i, -5.0])) for i in range(1, 5)]
    assert mgr.request(Request.MISSION, 0.0, _state(np.array([0.0, 0.0, -5.0]))) is None
    plan = mgr._plan
    w1, w3 = plan.times[1], plan.times[3]  # type: ignore[union-attr]
    t = np.arange(w1, w3, 0.01)
    v = np.array([np.linalg.norm(plan.at(float(tt)).x_dot) for tt in t])  # type: ignore[union-attr]
    assert v.min() >= 0.8 * speed, f"slowed to {v.min():.2f} m/s between W1 and W3"
    assert v.max() <= 1.05 * speed


def test_a_corner_slows_only_as_much_as_its_turn_needs() -> None:
    speeds = []
    for deg in (10.0, 45.0, 135.0):
        a = math.radians(deg)
        turn = np.array([0.0, 0.0, 0.0]) + 20.0 * np.array([math.sin(a), math.cos(a), 0.0])
        pts = [np.array([0.0, -40.0, -5.0]), np.array([0.0, -20.0, -5.0]), np.zeros(3) - [0, 0, 5],
               turn - [0, 0, 5], 2 * turn - [0, 0, 5]]  # fmt: skip
        plan = plan_mission(pts, [5.0] * 4, 9.3)
        speeds.append(float(np.linalg.norm(plan.at(float(plan.times[2])).x_dot)))
    assert speeds[0] > 0.95 * 5.0  # a 10 degree turn: almost at cruise
    assert speeds[0] > speeds[1] > speeds[2]  # the sharper the turn, the slower


def test_a_mission_the_planner_cannot_fly_is_refused_with_its_reason() -> None:
    air = _state(np.array([0.0, 0.0, -5.0]))
    far = MissionStep("waypoint", 1, np.array([MAX_LEG_M * 2.0, 0.0, -5.0]))
    mgr = _manager([far])
    assert mgr.request(Request.TAKEOFF, 0.0, _state(np.zeros(3))) is None
    assert mgr.request(Request.HOLD, 0.5, air) is None
    why = mgr.request(Request.MISSION, 1.0, air)
    assert why is not None and "cannot be flown" in why and "leg 0" in why, why
    assert mgr.mode is Mode.HOLD  # nothing changed: the vehicle holds where it was
    ref, rep = mgr.reference(1.1, air)
    np.testing.assert_allclose(ref.x, air.x, atol=1e-9)
    assert not rep.reached and not rep.notes
    with pytest.raises(PlanError, match="finite"):
        plan_mission([np.zeros(3), np.array([np.nan, 0.0, 0.0])], [1.0], 4.0)


@pytest.mark.parametrize(
    ("points", "speeds"),
    [
        ([(0, 0, -1), (-2, 0, -12), (12, 0, -1), (36, 0, -22), (52, 44, -1)], [1, 1, 7, 9]),
        ([(0, 0, -1), (0, 1, -1), (-6, 0, -1), (0, 5, -1), (1, 0, -1), (0, 0, -1)],
         [1, 1, 3, 3, 7]),
    ],
)  # fmt: skip
def test_a_slow_leg_beside_a_fast_one_plans(
    points: list[tuple[float, float, float]], speeds: list[float]
) -> None:
    # found by Hypothesis above (limit 1 m/s^2): a slow leg's ends were shrunk towards
    # rest to keep it in its box while its time grew as their speeds fell, so the
    # overshoot (end speed x leg time) never shrank and the time grew without bound:
    # division by zero, NaN, and the mission refused with PlanError
    pts = np.array(points, dtype=float)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        plan = plan_mission(list(pts), speeds, 1.0)
    assert math.isfinite(plan.duration_s)
    _check_box_and_limit(plan, pts, 1.0)
    _check_speed(plan, pts, speeds)
    # flown through its corners, not the stop-at-every-point plan
    assert max(np.linalg.norm(plan.at(float(t)).x_dot) for t in plan.times[1:-1]) > 0.1


@settings(max_examples=200, deadline=None)
@given(
    p0=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
    p1=st.lists(st.floats(-100, 100), min_size=3, max_size=3),
    speed=st.floats(0.0, 20.0),
    t=st.floats(-5.0, 200.0),
)
def test_point_to_point_is_its_three_blends_to_the_bit(
    p0: list[float], p1: list[float], speed: float, t: float
) -> None:
    # a landing's reference, evaluated at every step: one smooth step for the three axes
    # must give exactly what each axis's Blend of one step gives
    from autopilot.flight.planner import PointToPoint
    from mavcontract.trajectory.profiles import Blend, Step

    ptp = PointToPoint(np.array(p0), np.array(p1), speed)
    ref = ptp.at(t)
    tt = np.array([min(max(t, 0.0), ptp.duration_s + 1.0)])
    parts = [
        Blend(a, (Step(0.0, ptp.duration_s, b - a),)).eval(tt) for a, b in zip(p0, p1, strict=True)
    ]
    for got, i in ((ref.x, 0), (ref.x_dot, 1), (ref.x_ddot, 2), (ref.x_dddot, 3)):
        want = np.array([p[i][0] for p in parts])
        assert np.asarray(got).tobytes() == want.tobytes(), i


_BIT_PLAN = plan_mission(
    [np.array(p, float) for p in ((0, 0, -5), (20, 0, -5), (20, 15, -8), (0, 15, -5))],
    [4.0, 3.0, 5.0], 3.0, holds_s=[0.0, 2.0, 0.0, 0.0],
)  # fmt: skip


@settings(max_examples=300, deadline=None)
@given(t=st.one_of(st.floats(-10.0, 120.0), st.sampled_from([0.0, -0.0, math.nan, math.inf])))
def test_mission_plan_at_is_its_segment_search_to_the_bit(t: float) -> None:
    # at() (every step) finds the segment in plain floats; sample() and _segment use numpy:
    # both must give the same segment and time into it (the same bits), and at()'s one
    # product with the segment's rows must give what sample()'s Horner sums give
    ref = _BIT_PLAN.at(t)
    k, tt = _BIT_PLAN._segment(np.array([t]))
    x = float(tt[0])
    powers = np.array((1.0, x, x * x, x * x * x, (x * x) * (x * x), (x * x) * (x * x) * x))
    assert ref.vector.tobytes() == (powers @ _BIT_PLAN._rows[k[0]]).tobytes()
    if math.isfinite(t):
        for order in range(4):
            want = _BIT_PLAN.sample(np.array([t]), order)[0]
            got = ref.vector[3 * order : 3 * order + 3]
            assert np.allclose(got, want, rtol=1e-12, atol=1e-12), (order, got, want)
