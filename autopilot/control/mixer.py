"""Mixer: (F, M) -> four rotor thrusts, the inverse of the paper's Eq. 5 map.

'+' layout of Lee et al. (2010), body FRD: rotor 1 on +b1 (front), 2 on +b2
(right), 3 on -b1 (back), 4 on -b2 (left), each thrust along -b3. Rotors 1
and 3 spin clockwise seen from above, so their drag reacts on the body as
-c f_i about b3; 2 and 4 give +c f_i. With arm length d::

    F  = f1 + f2 + f3 + f4
    Mx = d (f4 - f2)          (roll: left rotor up rolls right)
    My = d (f1 - f3)          (pitch: front rotor up pitches nose up)
    Mz = c (-f1 + f2 - f3 + f4)

Saturation keeps, in order of priority: roll/pitch moment (scaled down only
if no thrust level can hold it), collective thrust (shifted as little as
possible), then yaw moment (scaled into what headroom is left). So thrust has
priority over yaw, and attitude control is never lost to a thrust demand.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from autopilot.control.types import Command
from mavcontract.presets import VehicleParams

__all__ = ["Mixer", "allocation_matrix"]


def allocation_matrix(arm_m: float, yaw_coeff_m: float) -> np.ndarray:
    """The 4x4 matrix A with [F, Mx, My, Mz] = A @ [f1, f2, f3, f4]."""
    d, c = arm_m, yaw_coeff_m
    return np.array(
        [
            [1.0, 1.0, 1.0, 1.0],
            [0.0, -d, 0.0, d],
            [d, 0.0, -d, 0.0],
            [-c, c, -c, c],
        ]
    )


@njit(cache=True)
def _yaw_scale(
    base: float, rp: np.ndarray, yaw: np.ndarray, f_max: float
) -> float:  # pragma: no cover - compiled
    """Largest s in [0, 1] with 0 <= base + rp + s yaw <= f_max, or -1 if none."""
    lo, hi = 0.0, 1.0
    for i in range(4):
        f0 = base + rp[i]
        if abs(yaw[i]) < 1e-12:
            if f0 < -1e-12 or f0 > f_max + 1e-12:
                return -1.0
            continue
        a = -f0 / yaw[i]
        b = (f_max - f0) / yaw[i]
        lo = max(lo, min(a, b))
        hi = min(hi, max(a, b))
    return hi if hi >= lo else -1.0


@njit(cache=True)
def mix(
    thrust: float, moment: np.ndarray, d: float, c: float, f_max: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Rotor thrusts [N] in [0, f_max], written to ``out`` (4,), for the wanted
    thrust [N] and moment [N m]."""
    rp = np.empty(4)
    rp[0] = moment[1] / (2.0 * d)
    rp[1] = -moment[0] / (2.0 * d)
    rp[2] = -rp[0]
    rp[3] = -rp[1]
    spread = rp.max() - rp.min()
    if spread > f_max:
        rp *= f_max / spread
    y = moment[2] / (4.0 * c)
    yaw = np.array([-y, y, -y, y])
    base = thrust / 4.0
    scale = _yaw_scale(base, rp, yaw, f_max)
    if scale < 0.0:
        # Thrust cannot be kept with this roll/pitch: shift it as little as possible.
        base = min(max(base, -rp.min()), f_max - rp.max())
        scale = max(0.0, _yaw_scale(base, rp, yaw, f_max))
    for i in range(4):
        out[i] = min(f_max, max(0.0, base + rp[i] + scale * yaw[i]))


class Mixer:
    """Saturating mixer for one airframe."""

    def __init__(self, vehicle: VehicleParams) -> None:
        self._d = vehicle.arm_m
        self._c = vehicle.yaw_coeff_m
        self._f_max = vehicle.rotor_max_thrust_n
        #: (arm [m], yaw coefficient [m], rotor max thrust [N]): :func:`mix`'s figures
        self.figures = (self._d, self._c, self._f_max)

    def mix(self, cmd: Command) -> np.ndarray:
        """Rotor thrusts (4,) [N], each in [0, rotor_max_thrust_n]."""
        out = np.empty(4)
        mix(cmd.thrust_n, cmd.moment_nm, self._d, self._c, self._f_max, out)
        return out
