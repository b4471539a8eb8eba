"""Each leg is flown at its set speed (the DO_CHANGE_SPEED speed in force for it):
Hypothesis over random missions, the reference sampled densely between the
waypoints' times.

The rule (the planner's docstring, *Speed changes*): a speed change at a waypoint
is flown inside the faster of its two legs, so the slower leg is entered and left
at no more than the speed the waypoint may be passed at: the faster set speed, but
at most ``1 + ENTRY_EXCESS`` x the slower, and for a slower leg flown in more than
``SAMPLE_S`` proportionally closer to its speed (the margin is for a smooth speed
profile written as short legs, each at its mean speed, as the dense T2/T4/BRAKE
missions are). So leg i may be flown no faster than the larger of its set speed
and the speeds its two waypoints may be passed at (at rest at a stop: the start,
a hold, the end), plus 2 %.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, example, given, settings
from test_planner import MISSIONS

from autopilot.flight.planner import ENTRY_EXCESS, SAMPLE_S, MissionPlan, plan_mission


def allowed_leg_speeds(pts: np.ndarray, speeds: np.ndarray, stop: np.ndarray) -> np.ndarray:
    """The fastest [m/s] each leg may be flown, by the rule above (``stop`` per point)."""
    lo, hi = np.minimum(speeds[:-1], speeds[1:]), np.maximum(speeds[:-1], speeds[1:])
    flown_s = np.linalg.norm(np.diff(pts, axis=0), axis=1) / speeds
    slower_s = np.where(speeds[:-1] <= speeds[1:], flown_s[:-1], flown_s[1:])
    excess = ENTRY_EXCESS * np.minimum(1.0, SAMPLE_S / slower_s)
    at_point = np.zeros(len(speeds) + 1)
    at_point[1:-1] = np.minimum(hi, (1.0 + excess) * lo)
    at_point[stop] = 0.0
    return np.maximum.reduce([speeds, at_point[:-1], at_point[1:]])


def fastest_per_leg(plan: MissionPlan, n_legs: int) -> np.ndarray:
    """The largest speed [m/s] of the reference between given points i and i + 1."""
    out = np.zeros(n_legs)
    for i in range(n_legs):
        t = np.linspace(plan.times[i], plan.times[i + 1], 1000)
        out[i] = np.linalg.norm(plan.sample(t, 1), axis=1).max()
    return out


@settings(max_examples=300, deadline=None)
@given(*MISSIONS)
@example(  # found on main by Hypothesis: a 1 m leg at 0.5 m/s after one at 1 m/s, flown at 0.83
    points=[(0.0, 1.0, -1.0), (0.0, 0.0, -1.0), (0.0, -1.0, -1.0)],
    speeds=[1.0, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0],
    holds=[0.0] * 8,
    limit=1.0,
    jerk=math.inf,
)
@example(  # and on main a 4 m leg at 0.5 m/s between 15 m/s legs was flown at 6.5 m/s
    points=[(0.0, 0.0, -1.0), (60.0, 0.0, -1.0), (64.0, 0.0, -1.0), (64.0, 60.0, -1.0)],
    speeds=[15.0, 0.5, 15.0, 1.0, 1.0, 1.0, 1.0],
    holds=[0.0] * 8,
    limit=10.0,
    jerk=math.inf,
)
def test_no_leg_is_flown_faster_than_its_set_speed(
    points: list[tuple[float, float, float]], speeds: list[float], holds: list[float],
    limit: float, jerk: float,
) -> None:  # fmt: skip
    pts = np.array(points)
    n = len(pts)
    hold = [0.0, *holds[1 : n - 1], 0.0]
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    assume(lengths.min() > 1e-3)  # no repeated point: each given leg is a planned leg
    plan = plan_mission(list(pts), speeds[: n - 1], limit, hold, max_jerk_m_s3=jerk)
    stop = np.array([True, *(h > 0.0 for h in hold[1:-1]), True])
    allowed = allowed_leg_speeds(pts, np.array(speeds[: n - 1]), stop)
    fastest = fastest_per_leg(plan, n - 1)
    worst = int(np.argmax(fastest / allowed))
    assert fastest[worst] <= 1.02 * allowed[worst], (
        f"leg {worst}: {fastest[worst]:.2f} m/s, set {speeds[worst]:g} m/s, "
        f"allowed {allowed[worst]:.2f} m/s"
    )
    # and kept to its speed without crawling: at most twice as long as from rest to rest
    # within its speed and the limits, times the factor it says it slowed the leg by, if
    # over 1 (a leg entered moving backwards, at a reversal, takes up to 1.5 x; a leg
    # held to its speed while it swung out of its box once took 30 x)
    flown_s = np.diff(plan.times) - np.array([0.0, *hold[1 : n - 1]])
    rest_to_rest_s = np.maximum.reduce([
        1.875 * lengths / np.array(speeds[: n - 1]),
        np.sqrt(5.7735 * lengths / limit),
        np.cbrt(60.0 * lengths / jerk),
    ])  # fmt: skip
    assert (flown_s <= 2.0 * rest_to_rest_s * np.maximum(plan.leg_factors, 1.0)).all()


@pytest.mark.parametrize("after", [10.0, 1.0])
def test_an_inspection_pass_is_flown_at_its_set_speed(after: float) -> None:
    # 50 m at 10 m/s, a 20 m inspection pass at 1 m/s, then 50 m at `after`, on a line:
    # the pass is flown at 1 m/s from end to end (on main: entered at 6.3 and 5.5 m/s;
    # with only the entry caps, the spline's estimate ran backwards at the pass's end
    # and the pass crawled to 0.03 m/s)
    pts = [np.array([x, 0.0, -5.0]) for x in (0.0, 50.0, 70.0, 120.0)]
    plan = plan_mission(pts, [10.0, 1.0, after], 9.3, max_jerk_m_s3=30.0)
    t = np.linspace(plan.times[1], plan.times[2], 1000)
    speed = np.linalg.norm(plan.sample(t, 1), axis=1)
    assert speed.min() >= 0.95 and speed.max() <= 1.05, (speed.min(), speed.max())
