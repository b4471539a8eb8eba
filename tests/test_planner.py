"""Mission planning: per-leg slowing, holds, acceptance radii, a speed change in flight."""

from __future__ import annotations

import numpy as np
import pytest

from autopilot.control.types import State
from autopilot.flight.manager import FlightManager, MissionStep
from autopilot.flight.modes import Mode, Request
from autopilot.flight.planner import plan_mission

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
