"""A path flown faster or slower: the same curve in space, time scaled by a factor s.

``x_s(t) = x(s t)``, so velocity scales by s, acceleration by s^2 and jerk by
s^3, and the flight lasts ``duration / s``. The aggressiveness sweep flies
T1F, T4 and BRAKE this way, from gentle to past the airframe's thrust limit;
:func:`demanded_thrust_ratio` is its common yardstick (what the path asks of
the rotors at its worst instant, over what they can give).
"""

from __future__ import annotations

import numpy as np

from mavcontract.presets import VehicleParams
from mavcontract.trajectory import Trajectory, make_trajectory
from mavcontract.trajectory.base import Kinematics

__all__ = ["TimeScaled", "demanded_thrust_ratio", "scaled", "speed_for_ratio"]

SAMPLES_PER_S = 200  # how finely the peak demand is searched [1/s of the base path]


class TimeScaled(Trajectory):
    """``base`` flown ``s`` times as fast (s > 1: more aggressive)."""

    def __init__(self, base: Trajectory, s: float) -> None:
        if not s > 0.0:
            raise ValueError(f"speed scale must be > 0, not {s}")
        self.base, self.s = base, float(s)
        self.name = f"{base.name}x{self.s:.3f}"
        self.description = f"{base.name} at {self.s:.3f}x its speed"
        self.duration_s = base.duration_s / self.s

    def eval_enu(self, t: np.ndarray) -> Kinematics:
        s = self.s
        p, v, a, j = self.base.eval_enu(np.asarray(t, dtype=float) * s)
        return p, v * s, a * s * s, j * s**3


def scaled(name: str, s: float) -> Trajectory:
    """``name`` (a catalogue path) at ``s`` times its speed (itself for s = 1)."""
    base = make_trajectory(name)
    return base if s == 1.0 else TimeScaled(base, s)


def demanded_thrust_ratio(traj: Trajectory, vehicle: VehicleParams) -> float:
    """Peak thrust the reference demands, m |g e3 - a_d|, over the airframe's maximum
    (hover alone is m g / f_max = 0.47 for the paper's vehicle; over 1 no law can follow)."""
    n = max(int(traj.duration_s * SAMPLES_PER_S * getattr(traj, "s", 1.0)), 2)
    g = traj.grid(np.linspace(0.0, traj.duration_s, n))
    need = np.linalg.norm(g.x_ddot - np.array([0.0, 0.0, vehicle.gravity_m_s2]), axis=1)
    return float(vehicle.mass_kg * need.max() / vehicle.max_total_thrust_n)


def speed_for_ratio(name: str, ratio: float, vehicle: VehicleParams) -> float:
    """The speed scale s at which ``name`` demands ``ratio`` of the maximum thrust
    (bisection; the demand grows with s since acceleration scales as s^2)."""
    lo, hi = 1e-3, 1.0
    while demanded_thrust_ratio(scaled(name, hi), vehicle) < ratio:
        hi *= 2.0
        if hi > 1e3:
            raise ValueError(f"{name} never demands {ratio} of the maximum thrust")
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if demanded_thrust_ratio(scaled(name, mid), vehicle) < ratio:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
