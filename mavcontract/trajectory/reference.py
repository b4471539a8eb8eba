"""The reference a trajectory gives at one instant: the setpoint every law tracks.

The same quantities travel as POSITION_TARGET_LOCAL_NED (x, v, a NED; yaw,
yaw rate), which is why the type is part of the contract (PX4's
``TrajectorySetpoint.msg`` is its twin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["Reference"]


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired flat outputs at one instant, world NED.

    Held as one 14-vector ``[x(3), x_dot(3), x_ddot(3), x_dddot(3), yaw, yaw_dot]``.

    Attributes
    ----------
    x : ndarray (3,)       position [m]
    x_dot : ndarray (3,)   velocity [m/s]
    x_ddot : ndarray (3,)  acceleration [m/s^2]
    x_dddot : ndarray (3,) jerk [m/s^3]
    yaw : float            heading [rad], 0 = north
    yaw_dot : float        heading rate [rad/s]
    """

    vector: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return self.vector[0:3]

    @property
    def x_dot(self) -> np.ndarray:
        return self.vector[3:6]

    @property
    def x_ddot(self) -> np.ndarray:
        return self.vector[6:9]

    @property
    def x_dddot(self) -> np.ndarray:
        return self.vector[9:12]

    @property
    def yaw(self) -> float:
        return float(self.vector[12])

    @property
    def yaw_dot(self) -> float:
        return float(self.vector[13])

    @staticmethod
    def of(
        x: ArrayLike,
        x_dot: ArrayLike = (0.0, 0.0, 0.0),
        x_ddot: ArrayLike = (0.0, 0.0, 0.0),
        x_dddot: ArrayLike = (0.0, 0.0, 0.0),
        yaw: float = 0.0,
        yaw_dot: float = 0.0,
    ) -> Reference:
        """From its parts (copied into one vector)."""
        return Reference(np.concatenate([x, x_dot, x_ddot, x_dddot, [yaw, yaw_dot]]).astype(float))
