"""Value types shared by the estimator, the control laws and the supervisor.

Frames: world NED, body FRD. Quaternions are scalar-last ``[x, y, z, w]`` and
rotate body vectors into the world frame (``v_world = R(q) v_body``). Key names
follow RotorPy (``x, v, q, w`` and ``x, x_dot, x_ddot, ...``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from autopilot.control.rotation import quat_to_euler

__all__ = ["Command", "Reference", "State"]


@dataclass(frozen=True, slots=True)
class State:
    """Vehicle state as the laws see it (truth or estimate).

    Held as one 13-vector ``[x(3), v(3), q(4), w(3)]`` so compiled kernels
    take it whole; the named parts are views.

    Attributes
    ----------
    x : ndarray (3,)  position, world NED [m]
    v : ndarray (3,)  velocity, world NED [m/s]
    q : ndarray (4,)  attitude, body->world, scalar-last [x, y, z, w]
    w : ndarray (3,)  body angular rate, FRD [rad/s]
    """

    vector: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return self.vector[0:3]

    @property
    def v(self) -> np.ndarray:
        return self.vector[3:6]

    @property
    def q(self) -> np.ndarray:
        return self.vector[6:10]

    @property
    def w(self) -> np.ndarray:
        return self.vector[10:13]

    def euler(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw [rad] (ZYX convention)."""
        return quat_to_euler(self.q)

    @staticmethod
    def of(x: ArrayLike, v: ArrayLike, q: ArrayLike, w: ArrayLike) -> State:
        """From its parts (copied into one vector)."""
        return State(np.concatenate([x, v, q, w]).astype(float))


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


class Command(NamedTuple):
    """What every law returns: collective thrust and body moment (immutable;
    a NamedTuple because it is built every step and is cheaper than a dataclass).

    Attributes
    ----------
    thrust_n : float       collective thrust along -b3 [N] (>= 0)
    moment_nm : ndarray (3,) body moment, FRD [N m]
    law : str              name of the law that produced it
    """

    thrust_n: float
    moment_nm: np.ndarray
    law: str
