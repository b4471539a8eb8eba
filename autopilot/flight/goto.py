"""Go to (DO_REPOSITION): fly to a point and hold there, as PX4's Hold mode does.

The way there is one leg of the mission planner (``plan_mission``), started
with the velocity and acceleration the reference has now, so a Go to asked
in full flight bends the path instead of stopping first; it ends at rest on
the point, which the plan then holds. The heading turns from ``yaw0`` to
``yaw1`` [rad] along the same time as a smoothstep (or over
``YAW_TURN_S_PER_RAD`` per radian of turn if that is longer), the short way.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.types import Reference
from autopilot.flight.planner import Hold, MissionPlan, plan_mission

__all__ = ["YAW_TURN_S_PER_RAD", "GotoPlan"]

#: the slowest heading change [s per rad] a Go to turns at (ours: about 30 deg/s peak)
YAW_TURN_S_PER_RAD = 3.0


class GotoPlan:
    """From the reference ``x0`` [m] (moving at ``v0`` [m/s], ``a0`` [m/s^2]) to ``x1``
    [m, NED] at ``speed_m_s``, then hold; heading ``yaw0`` -> ``yaw1`` [rad].

    Raises ``PlanError`` (autopilot.flight.planner) for a point the planner refuses.
    """

    def __init__(
        self, x0: np.ndarray, v0: np.ndarray, a0: np.ndarray, x1: np.ndarray, speed_m_s: float,
        yaw0: float, yaw1: float, max_accel_m_s2: float, max_jerk_m_s3: float,
    ) -> None:  # fmt: skip
        self.x1 = np.asarray(x1, dtype=float)
        self._path: Hold | MissionPlan
        if float(np.linalg.norm(self.x1 - x0)) < 1e-3 and not np.any(v0):
            self._path = Hold(self.x1)
        else:
            self._path = plan_mission([np.asarray(x0, float), self.x1], [speed_m_s], max_accel_m_s2,
                                      None, v0, a0, max_jerk_m_s3)  # fmt: skip
        self.yaw0 = yaw0
        self.turn = (yaw1 - yaw0 + math.pi) % (2.0 * math.pi) - math.pi
        self.turn_s = max(self._path.duration_s, abs(self.turn) * YAW_TURN_S_PER_RAD, 1e-3)
        self.duration_s = self._path.duration_s

    def at(self, t: float) -> Reference:
        ref = self._path.at(t)
        s = min(max(t / self.turn_s, 0.0), 1.0)
        yaw = self.yaw0 + self.turn * s * s * (3.0 - 2.0 * s)
        yaw_rate = self.turn * 6.0 * s * (1.0 - s) / self.turn_s
        vector = ref.vector.copy()
        vector[12] = (yaw + math.pi) % (2.0 * math.pi) - math.pi
        vector[13] = yaw_rate
        return Reference(vector)
