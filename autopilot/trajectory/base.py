"""Trajectory interface: the paper's (x, y, z) references, sampled in NED.

The paper writes positions with z up; we read them as ENU metres relative to
home (x east, y north, z up) and convert once, here: NED = (y, x, -z).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from autopilot.control.types import Reference

__all__ = ["ReferenceGrid", "Trajectory", "enu_to_ned"]

Kinematics = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def enu_to_ned(a: np.ndarray) -> np.ndarray:
    """(N, 3) ENU vectors to NED."""
    return np.stack([a[:, 1], a[:, 0], -a[:, 2]], axis=1)


@dataclass(frozen=True)
class ReferenceGrid:
    """A reference sampled at times ``t`` (N,): NED arrays (N, 3) and yaw (N,)."""

    t: np.ndarray
    x: np.ndarray
    x_dot: np.ndarray
    x_ddot: np.ndarray
    x_dddot: np.ndarray
    yaw: np.ndarray
    yaw_dot: np.ndarray

    def at(self, k: int) -> Reference:
        """The :class:`Reference` of sample ``k``."""
        return Reference(
            self.x[k], self.x_dot[k], self.x_ddot[k], self.x_dddot[k],
            float(self.yaw[k]), float(self.yaw_dot[k]),
        )  # fmt: skip


class Trajectory(ABC):
    """A time-parametrised reference: position and its first three derivatives."""

    #: short name used on the command line (``T1`` ...)
    name: str
    #: what it is and where it comes from
    description: str
    #: flight duration [s]
    duration_s: float

    @abstractmethod
    def eval_enu(self, t: np.ndarray) -> Kinematics:
        """Position, velocity, acceleration, jerk, each (N, 3), ENU, at times ``t`` (N,) [s]."""

    def grid(self, t: np.ndarray) -> ReferenceGrid:
        """The reference at times ``t``, converted to NED; yaw held at north."""
        t = np.asarray(t, dtype=float)
        p, v, a, j = self.eval_enu(t)
        zeros = np.zeros_like(t)
        return ReferenceGrid(
            t, enu_to_ned(p), enu_to_ned(v), enu_to_ned(a), enu_to_ned(j), zeros, zeros
        )

    def sample(self, t: float) -> Reference:
        """The reference at one time ``t`` [s]."""
        return self.grid(np.array([t])).at(0)
