"""Trajectory interface: the paper's (x, y, z) references, sampled in NED.

The paper writes positions with z up; we read them as ENU metres relative to
home (x east, y north, z up) and convert once, here: NED = (y, x, -z).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from mavcontract.trajectory.reference import Reference

__all__ = ["ReferenceGrid", "Trajectory", "enu_to_ned"]

Kinematics = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def enu_to_ned(a: np.ndarray) -> np.ndarray:
    """(N, 3) ENU vectors to NED."""
    return np.stack([a[:, 1], a[:, 0], -a[:, 2]], axis=1)


@dataclass(frozen=True)
class ReferenceGrid:
    """A reference sampled at times ``t`` (N,): one (N, 14) array of
    :class:`Reference` vectors, with NED views x, x_dot, x_ddot, x_dddot (N, 3)."""

    t: np.ndarray
    vectors: np.ndarray

    @property
    def x(self) -> np.ndarray:
        return self.vectors[:, 0:3]

    @property
    def x_dot(self) -> np.ndarray:
        return self.vectors[:, 3:6]

    @property
    def x_ddot(self) -> np.ndarray:
        return self.vectors[:, 6:9]

    @property
    def x_dddot(self) -> np.ndarray:
        return self.vectors[:, 9:12]

    def at(self, k: int) -> Reference:
        """The :class:`Reference` of sample ``k`` (a view, no copy)."""
        return Reference(self.vectors[k])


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
        yaw = np.zeros((t.size, 2))  # heading north, no rate
        parts = [enu_to_ned(p), enu_to_ned(v), enu_to_ned(a), enu_to_ned(j), yaw]
        return ReferenceGrid(t, np.ascontiguousarray(np.hstack(parts)))

    def sample(self, t: float) -> Reference:
        """The reference at one time ``t`` [s]."""
        return self.grid(np.array([t])).at(0)
