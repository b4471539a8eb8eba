"""The land detector: when a landing multicopter is on the ground, as PX4's works in spirit.

PX4's multicopter land detector does not trust a height: it declares the
vehicle landed when, for a trigger time, the thrust is low, nothing moves
vertically and nothing rotates (the ground carries the weight the rotors no
longer do). A height estimate can be wrong by metres (a GPS or baro that
froze, GPS height alone); the physics of ground contact is not. Here the
vehicle is landed once, for ``LANDED_FOR_S`` sim seconds without a break:

- the estimated vertical speed is under ``LANDED_SPEED_M_S`` (PX4's
  LNDMC_Z_VEL_MAX) and the body rate under ``LANDED_RATE_RAD_S`` (PX4's
  LNDMC_ROT_MAX, 20 deg/s), and
- either the estimated height is under ``LANDED_ALT_M`` (the estimate says
  ground), or the rotors give less than ``LOW_THRUST_SHARE`` of the weight:
  in the air, half the weight missing for a second would sink the vehicle at
  5 m/s, so with no vertical speed something else holds it up.

The LAND reference keeps descending at MPC_LAND_SPEED until the vehicle has
landed (:mod:`autopilot.flight.descent`), so on the ground the position loop's
thrust falls whatever height the estimate believes. No I/O.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["LANDED_FOR_S", "LandDetector"]

LANDED_ALT_M = 0.15  # estimated height [m] that counts as the ground
LANDED_SPEED_M_S = 0.25  # PX4 LNDMC_Z_VEL_MAX
LANDED_RATE_RAD_S = math.radians(20.0)  # PX4 LNDMC_ROT_MAX
LOW_THRUST_SHARE = 0.5  # collective thrust / weight under which the ground must carry it
LANDED_FOR_S = 1.0  # PX4 LNDMC_TRIG_TIME


class LandDetector:
    """Landed or not, from the estimate and the thrust, held for ``LANDED_FOR_S``."""

    def __init__(self) -> None:
        self._since: float | None = None  # sim time [s] the conditions began to hold

    def reset(self) -> None:
        """Start again (a new landing)."""
        self._since = None

    def update(self, t: float, alt_m: float, v_down_m_s: float, rate_rad_s: np.ndarray,
               thrust_share: float) -> bool:  # fmt: skip
        """At sim time ``t`` [s]: estimated height [m] and vertical speed [m/s, NED
        down], body rate [rad/s] (3,), last collective thrust over the weight.
        True once the vehicle has been on the ground for ``LANDED_FOR_S``."""
        still = (abs(v_down_m_s) < LANDED_SPEED_M_S
                 and float(np.linalg.norm(rate_rad_s)) < LANDED_RATE_RAD_S)  # fmt: skip
        down = alt_m < LANDED_ALT_M or thrust_share < LOW_THRUST_SHARE
        if not (still and down):
            self._since = None
            return False
        if self._since is None:
            self._since = t
        return t - self._since >= LANDED_FOR_S
