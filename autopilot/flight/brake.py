"""Come to rest first: LAND and RTL entered while the vehicle moves.

Those modes' plans start from rest at a point (LAND's descent, RTL's climb).
Started where the vehicle is while it flies a mission leg, they asked a step of
the whole velocity: a LAND at 3.7 m/s tilted the vehicle 37 degrees under the
Euler law, it swung back and forth at up to 2.6 m/s on its way down and touched
down tilted 11.6 degrees (``tests/test_brake_sitl.py``; the GPS-loss failsafe's
LAND pitched 44 degrees). PX4's land setpoints brake from the velocity flown to
rest, jerk-limited. :class:`Braked` does that: from the estimated position at
the estimated velocity, a straight deceleration whose magnitude ramps at the
jerk limit up to the acceleration limit, holds it, and ramps back to zero just
as the speed reaches zero (an S-curve, point-symmetric in speed, so it covers
speed x duration / 2); then it flies the mode's own plan from the stopping
point. Braked at PX4's limits: 22.8 degrees, 0.75 m/s, 2.5 degrees.

HOLD keeps its hard stop where it is entered: a geofence breach's HOLD must stop
nearest the fence (on an 8 m fence crossed at 3 m/s, braked at these limits the
vehicle came to rest 14 m out, against under 12 m stopping hard).

Units: NED metres, seconds. No I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple, Protocol

import numpy as np

from autopilot.control.types import Reference, reference_of
from mavcontract.presets import MissionParams

__all__ = ["BRAKE_MIN_M_S", "BrakeLimits", "Braked", "SCurveStop", "stopping_distance_m"]

#: under this speed [m/s] a mode starts from rest where it is, as it did before (ours:
#: a step that small is what a hover's estimate wanders by)
BRAKE_MIN_M_S = 0.3


class BrakeLimits(NamedTuple):
    """How hard a brake may be: PX4's MPC_ACC_HOR [m/s^2] and MPC_JERK_AUTO [m/s^3]."""

    accel_m_s2: float
    jerk_m_s3: float

    @classmethod
    def of(cls, mission: MissionParams) -> BrakeLimits:
        """The limits a preset's (or the parameters') mission group sets."""
        return cls(mission.brake_accel_m_s2, mission.brake_jerk_m_s3)


class Plan(Protocol):
    """What a mode flies: the reference at ``t`` [s] after it began, and how long."""

    duration_s: float

    def at(self, t: float) -> Reference: ...


class SCurveStop:
    """A stop along a line from ``speed_m_s`` [m/s], no acceleration to begin with, at most
    ``accel_m_s2`` and ``jerk_m_s3``: distance, speed, acceleration and jerk at ``t`` [s]
    (along the initial direction of motion), and the duration ``duration_s``."""

    def __init__(self, speed_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> None:
        self.v0, self.jerk = speed_m_s, jerk_m_s3
        self.peak = min(accel_m_s2, math.sqrt(speed_m_s * jerk_m_s3))  # triangular if slow
        self.ramp_s = self.peak / jerk_m_s3
        self.hold_s = speed_m_s / self.peak - self.ramp_s
        self.duration_s = 2.0 * self.ramp_s + self.hold_s
        self.distance_m = 0.5 * speed_m_s * self.duration_s

    def at(self, t: float) -> tuple[float, float, float, float]:
        j, a_p, r = self.jerk, self.peak, self.ramp_s
        if t <= 0.0:
            return 0.0, self.v0, 0.0, 0.0
        if t >= self.duration_s:
            return self.distance_m, 0.0, 0.0, 0.0
        if t < r:  # the deceleration grows
            return self.v0 * t - j * t**3 / 6.0, self.v0 - 0.5 * j * t * t, -j * t, -j
        s1, v1 = self.v0 * r - j * r**3 / 6.0, self.v0 - 0.5 * j * r * r
        if t < r + self.hold_s:  # held at its peak
            u = t - r
            return s1 + v1 * u - 0.5 * a_p * u * u, v1 - a_p * u, -a_p, 0.0
        u, h = t - r - self.hold_s, self.hold_s
        s2, v2 = s1 + v1 * h - 0.5 * a_p * h * h, v1 - a_p * h
        return (s2 + v2 * u - 0.5 * a_p * u * u + j * u**3 / 6.0,
                v2 - a_p * u + 0.5 * j * u * u, -a_p + j * u, j)  # fmt: skip


def stopping_distance_m(speed_m_s: float, accel_m_s2: float, jerk_m_s3: float) -> float:
    """How far [m] :class:`SCurveStop` runs from ``speed_m_s``."""
    return SCurveStop(speed_m_s, accel_m_s2, jerk_m_s3).distance_m


class Braked:
    """From ``x0`` [m] moving at ``v0`` [m/s] to rest at the stopping point within
    ``limits``, then ``then(stop)``: the mode's plan made from that point. Under ``BRAKE_MIN_M_S``
    there is no brake and the mode's plan starts at ``x0``.

    The brake's heading is the heading ``then`` starts with, so the yaw does what
    the mode's plan alone would do. Its length is a whole number of control steps
    ``ts_s``, so a plan integrated on that grid (LAND's descent) stays on it.
    """

    def __init__(
        self, x0: np.ndarray, v0: np.ndarray, then: Callable[[np.ndarray], Plan],
        limits: BrakeLimits, ts_s: float,
    ) -> None:  # fmt: skip
        x0, v0 = np.asarray(x0, dtype=float), np.asarray(v0, dtype=float)
        speed = float(np.linalg.norm(v0))
        self.stop = x0.copy()
        self._x0, self._u = x0, v0 / speed if speed > 0.0 else v0
        self._brake: SCurveStop | None = None
        self.brake_s = 0.0
        if speed >= BRAKE_MIN_M_S:
            self._brake = SCurveStop(speed, *limits)
            self.stop = x0 + self._u * self._brake.distance_m
            self.brake_s = math.ceil(self._brake.duration_s / ts_s - 1e-9) * ts_s
        self.then = then(self.stop)
        self._yaw = self.then.at(0.0).vector[12]
        self.duration_s = self.brake_s + self.then.duration_s

    def at(self, t: float) -> Reference:
        if self._brake is None or t >= self.brake_s:
            return self.then.at(t - self.brake_s)
        s, v, a, j = self._brake.at(t)
        u = self._u
        vector = np.concatenate((self._x0 + s * u, v * u, a * u, j * u, (self._yaw, 0.0)))
        return reference_of(vector)
