"""The brake to rest before LAND and RTL (autopilot/flight/brake.py): it starts at
the velocity flown, stays within PX4's MPC_ACC_HOR, stops at the point it names without
overshooting it, and the mode's own plan goes on from there."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.types import State
from autopilot.flight.brake import BRAKE_MIN_M_S, Braked, BrakeLimits, stopping_distance_m
from autopilot.flight.descent import Descent
from autopilot.flight.manager import FlightManager
from autopilot.flight.modes import Mode
from autopilot.flight.planner import Hold, PointToPoint
from mavcontract.presets import MissionParams

TS = 0.01
PX4 = BrakeLimits.of(MissionParams())


def _profile(plan: Braked, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    refs = [plan.at(t) for t in np.arange(0.0, t_end, TS)]
    return tuple(np.array([getattr(r, k) for r in refs]) for k in ("x", "x_dot", "x_ddot"))  # type: ignore[return-value]


def test_px4s_defaults() -> None:
    assert BrakeLimits(3.0, 4.0) == PX4  # MPC_ACC_HOR, MPC_JERK_AUTO


components = st.floats(-12.0, 12.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(v=st.tuples(components, components, st.floats(-3.0, 3.0)),
       accel=st.floats(2.0, 15.0), jerk=st.floats(1.0, 80.0))  # fmt: skip
def test_a_brake_from_any_velocity_is_smooth_and_stops_on_its_point(
    v: tuple[float, float, float], accel: float, jerk: float
) -> None:
    x0, v0 = np.array([3.0, -2.0, -10.0]), np.array(v)
    plan = Braked(x0, v0, Hold, BrakeLimits(accel, jerk), TS)
    speed = float(np.linalg.norm(v0))
    if speed < BRAKE_MIN_M_S:
        assert plan.brake_s == 0.0 and np.array_equal(plan.stop, x0)
        return
    x, vel, a = _profile(plan, plan.brake_s + 1.0)
    np.testing.assert_allclose(x[0], x0, atol=1e-9)  # from where it is...
    np.testing.assert_allclose(vel[0], v0, atol=1e-6)  # ...at the velocity it flies
    d = stopping_distance_m(speed, accel, jerk)
    np.testing.assert_allclose(plan.stop, x0 + v0 / speed * d, rtol=1e-12)
    along = (x - x0) @ (v0 / speed)
    assert along.max() <= d + 1e-6  # never past the stopping point
    assert np.all(np.linalg.norm(vel, axis=1) <= speed + 1e-6)
    assert np.linalg.norm(a, axis=1).max() <= accel * (1.0 + 1e-6)
    # each derivative is the one of the line above it (no jump anywhere)
    np.testing.assert_allclose(np.diff(x, axis=0) / TS, (vel[1:] + vel[:-1]) / 2, atol=2e-3)
    np.testing.assert_allclose(np.diff(vel, axis=0) / TS, (a[1:] + a[:-1]) / 2,
                               atol=jerk * TS)  # fmt: skip
    np.testing.assert_allclose(x[-1], plan.stop, atol=1e-6)  # at rest there
    assert np.linalg.norm(vel[-1]) < 1e-6
    assert abs(plan.brake_s / TS - round(plan.brake_s / TS)) < 1e-9  # on the step grid


def _state(x: np.ndarray, v: np.ndarray, yaw_quat: tuple[float, ...] = (0, 0, 0, 1)) -> State:
    return State.of(x, v, list(yaw_quat), [0.0, 0.0, 0.0])


def test_land_and_rtl_asked_at_speed_start_at_that_speed() -> None:
    """Each mode's plan is the brake and then its own, from the stopping point: before,
    each began at rest where the vehicle was, a step of the whole velocity."""
    x, v = np.array([10.0, 0.0, -5.0]), np.array([3.7, 0.0, 0.0])
    for mode, kind in ((Mode.LAND, Descent), (Mode.RTL, PointToPoint)):
        fm = FlightManager(2.5, 5.0, 9.3, ts_s=TS)
        fm._enter(mode, 0.0, _state(x, v))
        plan = fm._plan
        assert isinstance(plan, Braked) and isinstance(plan.then, kind), mode
        np.testing.assert_allclose(plan.at(0.0).x_dot, v, atol=1e-9)
        np.testing.assert_allclose(plan.at(plan.brake_s).x, plan.then.at(0.0).x)
        assert plan.stop[0] > x[0] + 3.0  # 3.7 m/s at 3 m/s^2: over 2 m just to slow down
        assert plan.at(plan.brake_s + 100.0).vector[12] == plan.then.at(100.0).vector[12]
    fm = FlightManager(2.5, 5.0, 9.3, ts_s=TS)
    fm._enter(Mode.HOLD, 0.0, _state(x, v))  # HOLD stops hard, nearest a fence it crossed
    assert isinstance(fm._plan, Hold)


def test_a_brake_limit_set_as_a_parameter_reaches_the_manager() -> None:
    fm = FlightManager(2.5, 5.0, 9.3, ts_s=TS, brake=BrakeLimits(6.0, 20.0))
    v = np.array([0.0, 4.0, 0.0])
    fm._enter(Mode.LAND, 0.0, _state(np.array([0.0, 0.0, -5.0]), v))
    assert isinstance(fm._plan, Braked)
    assert fm._plan.stop[1] == stopping_distance_m(4.0, 6.0, 20.0)
