"""Value types shared by the estimator, the control laws and the supervisor.

Frames: world NED, body FRD. Quaternions are scalar-last ``[x, y, z, w]`` and
rotate body vectors into the world frame (``v_world = R(q) v_body``). Key names
follow RotorPy (``x, v, q, w`` and ``x, x_dot, x_ddot, ...``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.control.rotation import quat_to_euler

__all__ = ["Command", "Reference", "State"]


@dataclass(frozen=True, slots=True)
class State:
    """Vehicle state as the laws see it (truth or estimate).

    Attributes
    ----------
    x : ndarray (3,)  position, world NED [m]
    v : ndarray (3,)  velocity, world NED [m/s]
    q : ndarray (4,)  attitude, body->world, scalar-last [x, y, z, w]
    w : ndarray (3,)  body angular rate, FRD [rad/s]
    """

    x: np.ndarray
    v: np.ndarray
    q: np.ndarray
    w: np.ndarray

    def euler(self) -> tuple[float, float, float]:
        """Roll, pitch, yaw [rad] (ZYX convention)."""
        return quat_to_euler(self.q)

    @staticmethod
    def from_vector(s: np.ndarray) -> State:
        """From a 13-vector ``[x(3), v(3), q(4), w(3)]``."""
        return State(s[0:3], s[3:6], s[6:10], s[10:13])


@dataclass(frozen=True, slots=True)
class Reference:
    """Desired flat outputs at one instant, world NED.

    Attributes
    ----------
    x : ndarray (3,)       position [m]
    x_dot : ndarray (3,)   velocity [m/s]
    x_ddot : ndarray (3,)  acceleration [m/s^2]
    x_dddot : ndarray (3,) jerk [m/s^3]
    yaw : float            heading [rad], 0 = north
    yaw_dot : float        heading rate [rad/s]
    """

    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    x_dddot: np.ndarray
    yaw: float = 0.0
    yaw_dot: float = 0.0


@dataclass(frozen=True, slots=True)
class Command:
    """What every law returns: collective thrust and body moment.

    Attributes
    ----------
    thrust_n : float       collective thrust along -b3 [N] (>= 0)
    moment_nm : ndarray (3,) body moment, FRD [N m]
    law : str              name of the law that produced it
    """

    thrust_n: float
    moment_nm: np.ndarray
    law: str
