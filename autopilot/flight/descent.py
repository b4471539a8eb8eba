"""The LAND descent, with PX4's speeds by height.

PX4's land mode descends at ``MPC_Z_V_AUTO_DN`` (1.5 m/s) high up, slows from
``MPC_LAND_ALT1`` (10 m) to reach ``MPC_LAND_SPEED`` (0.7 m/s) at
``MPC_LAND_ALT2`` (5 m), linearly in height between the two, and keeps that
speed until the land detector says it is down. Heights are above home (the
local NED origin, ``h = -z``), as PX4 uses them without a distance sensor.

The reference follows that speed limit through a critically damped second-order
response (``OMEGA_RAD_S``), so it starts from rest and its acceleration never
jumps: from rest to 1.5 m/s it peaks at 0.88 m/s^2 and its jerk at 3.8 m/s^3
(PX4's auto jerk limit, ``MPC_JERK_AUTO``, is 4 m/s^3). It slows early, for the
limit where it will be one lag (2 / omega) later: with PX4's defaults its speed stays
within 0.04 m/s of the limit at its height. (A limit that changes faster than that
response can follow, MPC_LAND_ALT1 close to MPC_LAND_ALT2, is passed a little
fast.) It is integrated once,
on the control step grid, when LAND begins; once the speed has settled at
``MPC_LAND_SPEED`` the rest is a straight line, so the reference keeps
descending below the ground until the vehicle has landed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.control.types import Reference, reference_of
from mavcontract.presets import MissionParams

__all__ = ["BELOW_GROUND_M", "OMEGA_RAD_S", "Descent", "DescentSpeeds"]

#: natural frequency of the speed response [rad/s] (ours)
OMEGA_RAD_S = 1.6
#: the speed counts as settled within this much of MPC_LAND_SPEED [m/s], its change [m/s^2]
_SETTLED = 1e-6
#: below home, where ``duration_s`` ends: the old target, pressing a little into the ground [m]
BELOW_GROUND_M = 0.3


@dataclass(frozen=True)
class DescentSpeeds:
    """PX4's descent parameters: speeds [m/s] and the heights above home [m] between
    which the speed goes from ``fast_m_s`` to ``land_m_s``."""

    fast_m_s: float  # MPC_Z_V_AUTO_DN
    land_m_s: float  # MPC_LAND_SPEED
    alt1_m: float  # MPC_LAND_ALT1
    alt2_m: float  # MPC_LAND_ALT2

    @classmethod
    def of(cls, mission: MissionParams) -> DescentSpeeds:
        """The speeds a preset's (or the parameters') mission group sets."""
        return cls(mission.descent_m_s, mission.land_speed_m_s, mission.land_alt1_m,
                   mission.land_alt2_m)  # fmt: skip

    def limit(self, h: float) -> float:
        """The descent speed [m/s] allowed at height ``h`` [m] above home."""
        if h <= self.alt2_m:
            return self.land_m_s
        if h >= self.alt1_m:
            return self.fast_m_s
        share = (h - self.alt2_m) / (self.alt1_m - self.alt2_m)
        return self.land_m_s + share * (self.fast_m_s - self.land_m_s)


class Descent:
    """Straight down from ``p0`` [m, NED], starting at rest, on a grid of ``ts_s`` [s]."""

    def __init__(self, p0: np.ndarray, speeds: DescentSpeeds, ts_s: float) -> None:
        self.p0 = np.asarray(p0, float)
        self.speeds, self.ts_s = speeds, ts_s
        z, v, a, j = self._integrate(-float(self.p0[2]), speeds, ts_s)
        self._z, self._v, self._a, self._j = z, v, a, j
        self._end_s = (len(z) - 1) * ts_s  # after this: a straight line at land_m_s
        below = np.flatnonzero(z >= BELOW_GROUND_M)
        self.duration_s = (
            float(below[0]) * ts_s if below.size
            else self._end_s + (BELOW_GROUND_M - z[-1]) / speeds.land_m_s
        )  # fmt: skip

    @staticmethod
    def _integrate(h0: float, speeds: DescentSpeeds, dt: float) -> tuple[np.ndarray, ...]:
        """RK4 of h' = -v, v' = a, a' = w^2 (limit(h) - v) - 2 w a from rest at ``h0``,
        step by step until the speed has settled at the land speed; z = -h."""
        w, land = OMEGA_RAD_S, speeds.land_m_s
        lag = 2.0 / w  # the response's lag [s]: slow for the limit where it will be by then

        def deriv(h: float, v: float, a: float) -> tuple[float, float, float]:
            target = min(speeds.limit(h), speeds.limit(h - lag * v))  # slow down in time
            return -v, a, w * w * (target - v) - 2.0 * w * a

        h, v, a = h0, 0.0, 0.0
        zs, vs, accs, jerks = [-h], [v], [a], [deriv(h, v, a)[2]]
        slowest = min(land, speeds.fast_m_s)
        steps = int(math.ceil((max(h0, 0.0) / slowest + 60.0) / dt))  # settles well before
        for _ in range(steps):
            k1 = deriv(h, v, a)
            k2 = deriv(h + 0.5 * dt * k1[0], v + 0.5 * dt * k1[1], a + 0.5 * dt * k1[2])
            k3 = deriv(h + 0.5 * dt * k2[0], v + 0.5 * dt * k2[1], a + 0.5 * dt * k2[2])
            k4 = deriv(h + dt * k3[0], v + dt * k3[1], a + dt * k3[2])
            h += dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0])
            v += dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            a += dt / 6.0 * (k1[2] + 2.0 * k2[2] + 2.0 * k3[2] + k4[2])
            jerk = deriv(h, v, a)[2]
            zs.append(-h)
            vs.append(v)
            accs.append(a)
            jerks.append(jerk)
            if h < speeds.alt2_m and abs(v - land) < _SETTLED and abs(a) < _SETTLED:
                break
        return np.array(zs), np.array(vs), np.array(accs), np.array(jerks)

    def at(self, t: float) -> Reference:
        """The reference at ``t`` [s] after LAND began (NED: v, a, j positive down)."""
        t = max(t, 0.0)
        x, y = float(self.p0[0]), float(self.p0[1])
        if t >= self._end_s:
            land = self.speeds.land_m_s
            z = float(self._z[-1]) + land * (t - self._end_s)
            v, a, j = land, 0.0, 0.0
        else:
            s = t / self.ts_s
            k = min(int(s), len(self._z) - 2)
            f = s - k
            z, v, a, j = (float(arr[k] + f * (arr[k + 1] - arr[k]))
                          for arr in (self._z, self._v, self._a, self._j))  # fmt: skip
        return reference_of(np.array((x, y, z, 0.0, 0.0, v, 0.0, 0.0, a, 0.0, 0.0, j, 0.0, 0.0)))
