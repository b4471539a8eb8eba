"""References the flight modes fly: hold, point to point, and a mission's waypoints.

All in world NED. A point-to-point move is a quintic (minimum-jerk shaped)
blend per axis from rest to rest. A mission's waypoints become one smooth,
time-parametrised reference: each leg takes its length over the speed in
force (DO_CHANGE_SPEED, else the default), and a quintic spline through the
waypoints at those times (at rest at both ends) gives continuous position,
velocity, acceleration and jerk. If that asks for more than the vehicle can
do (``max_accel`` along the path) the whole reference is slowed uniformly, by
the factor that brings it within the limit, and the planner says by how much.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline

from autopilot.control.types import Reference
from autopilot.trajectory.profiles import Blend, Step

__all__ = ["Hold", "MissionPlan", "PointToPoint", "plan_mission"]


class Hold:
    """Stay at ``x`` [m, NED]."""

    def __init__(self, x: np.ndarray) -> None:
        self.ref = Reference.of(np.asarray(x, dtype=float))
        self.duration_s = 0.0

    def at(self, t: float) -> Reference:
        return self.ref


class PointToPoint:
    """From ``p0`` to ``p1`` [m, NED], rest to rest, in ``duration_s``."""

    def __init__(
        self, p0: np.ndarray, p1: np.ndarray, speed_m_s: float, min_s: float = 1.0
    ) -> None:
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)
        distance = float(np.linalg.norm(self.p1 - self.p0))
        # a quintic blend peaks at 1.875 x its mean speed
        self.duration_s = max(min_s, 1.875 * distance / max(speed_m_s, 0.1))
        self._axes = [Blend(float(a), (Step(0.0, self.duration_s, float(b - a)),))
                      for a, b in zip(self.p0, self.p1, strict=True)]  # fmt: skip

    def at(self, t: float) -> Reference:
        tt = np.array([min(max(t, 0.0), self.duration_s + 1.0)])
        parts = [ax.eval(tt) for ax in self._axes]
        x, v, a, j = (np.array([p[i][0] for p in parts]) for i in range(4))
        return Reference.of(x, v, a, j)


@dataclass
class MissionPlan:
    """A smooth reference through waypoints, with the time each is reached."""

    times: np.ndarray  # (n,) [s] from the plan's start
    spline: object
    duration_s: float
    slowed_by: float  # 1.0 = as asked; 2.0 = twice as long

    def at(self, t: float) -> Reference:
        tt = min(max(t, 0.0), self.duration_s)
        s = self.spline
        x = s(tt)  # type: ignore[operator]
        v = s(tt, 1)  # type: ignore[operator]
        a = s(tt, 2)  # type: ignore[operator]
        j = s(tt, 3)  # type: ignore[operator]
        return Reference.of(x, v, a, j)


def plan_mission(
    points: list[np.ndarray], speeds: list[float], max_accel_m_s2: float
) -> MissionPlan:
    """Waypoints (NED) from the current position on; ``speeds[i]`` for leg i -> i+1."""
    pts = np.array(points, dtype=float)
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], legs > 1e-3])  # drop repeated points
    pts = pts[keep]
    speeds_kept = [s for s, k in zip(speeds, keep[1:], strict=True) if k]
    if len(pts) < 2:
        raise ValueError("a mission needs two distinct points")
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dt = np.array([max(leg / max(v, 0.1), 0.2) for leg, v in zip(legs, speeds_kept, strict=True)])
    # first and last legs start/end at rest: give them the time a rest-to-rest blend needs
    dt[0] *= 1.875
    dt[-1] *= 1.875
    times = np.concatenate([[0.0], np.cumsum(dt)])
    factor = 1.0
    for _ in range(8):
        t_scaled = times * factor
        rest = [(1, np.zeros(3)), (2, np.zeros(3))]  # zero velocity and acceleration
        spline = make_interp_spline(t_scaled, pts, k=5, bc_type=(rest, rest))
        probe = np.linspace(0.0, t_scaled[-1], max(200, 20 * len(pts)))
        peak = float(np.max(np.linalg.norm(spline(probe, 2), axis=1)))
        if peak <= max_accel_m_s2 or not math.isfinite(peak):
            break
        factor *= math.sqrt(peak / max_accel_m_s2) * 1.02
    return MissionPlan(times * factor, spline, float(times[-1] * factor), factor)
