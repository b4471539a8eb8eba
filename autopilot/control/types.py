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
from mavcontract.trajectory.reference import Reference

__all__ = ["Command", "Reference", "State", "reference_of", "state_of"]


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


_object_new = object.__new__
_set_state_vector = State.__dict__["vector"].__set__  # the slot's own setter
_set_reference_vector = Reference.__dict__["vector"].__set__


def state_of(vector: np.ndarray) -> State:
    """``State(vector)`` without the frozen dataclass's Python-level ``__init__`` (the
    same object; the hot paths build one every step). ``vector`` is not copied."""
    s = _object_new(State)
    _set_state_vector(s, vector)
    return s


def reference_of(vector: np.ndarray) -> Reference:
    """``Reference(vector)``, built as :func:`state_of` builds a State."""
    r = _object_new(Reference)
    _set_reference_vector(r, vector)
    return r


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
