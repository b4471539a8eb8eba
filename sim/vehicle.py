"""The simulated quadrotor: SE(3) rigid body, four rotors, ground contact.

Equations (paper Eq. 6-9, world NED, body FRD)::

    x' = v
    m v' = m g e3 - F R e3 + f_ext
    R' = R hat(w)           (integrated as the quaternion q' = 1/2 q (x) [w, 0])
    J w' = M - w x J w

Rotor thrusts are clamped to [0, f_max] and, if ``motor_tau_s > 0``, follow
their commands with first-order lag (exact discretisation, held over each RK4
sub-step). (F, M) come from the '+' layout (see ``autopilot.control.mixer``
for the inverse the controller uses). Integration is fixed-step RK4; the
quaternion is re-normalised after each sub-step so R stays on SO(3) to
machine precision.

Ground: the plane z = 0 (NED, so z > 0 is below ground). A vehicle that
reaches it with downward velocity stops: z = 0, v = 0, w = 0 (no bounce, no
slide). It leaves the ground when thrust exceeds weight.

This module knows only physics: it imports nothing from the autopilot.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Protocol

import numpy as np
from numba import njit

__all__ = ["Airframe", "Thrusting", "Vehicle", "hover_state", "world_to_body"]

STATE_SIZE = 13  # x(3) v(3) q(4, scalar-last) w(3)
_FLOAT64 = np.dtype(np.float64)  # (the one instance numpy's float64 arrays carry)


class Airframe(Protocol):
    """Physical parameters the vehicle needs (names as in the presets; SI units)."""

    @property
    def mass_kg(self) -> float: ...

    @property
    def jx_kgm2(self) -> float: ...

    @property
    def jy_kgm2(self) -> float: ...

    @property
    def jz_kgm2(self) -> float: ...

    @property
    def arm_m(self) -> float: ...

    @property
    def rotor_max_thrust_n(self) -> float: ...

    @property
    def yaw_coeff_m(self) -> float: ...

    @property
    def motor_tau_s(self) -> float: ...

    @property
    def gravity_m_s2(self) -> float: ...


@njit(cache=True)
def _derivative(
    s: np.ndarray, f: np.ndarray, f_ext: np.ndarray, p: np.ndarray, ds: np.ndarray
) -> None:  # pragma: no cover - compiled
    """ds/dt, written to ``ds`` (13,); ``p`` = [m, jx, jy, jz, d, c, g]."""
    m, jx, jy, jz, d, c, g = p[0], p[1], p[2], p[3], p[4], p[5], p[6]
    qx, qy, qz, qw = s[6], s[7], s[8], s[9]
    wx, wy, wz = s[10], s[11], s[12]
    thrust = f[0] + f[1] + f[2] + f[3]
    mx = d * (f[3] - f[1])
    my = d * (f[0] - f[2])
    mz = c * (-f[0] + f[1] - f[2] + f[3])
    # Third column of R(q): the body z axis in the world frame.
    b3x = 2.0 * (qx * qz + qy * qw)
    b3y = 2.0 * (qy * qz - qx * qw)
    b3z = 1.0 - 2.0 * (qx * qx + qy * qy)
    ds[0] = s[3]
    ds[1] = s[4]
    ds[2] = s[5]
    ds[3] = (-thrust * b3x + f_ext[0]) / m
    ds[4] = (-thrust * b3y + f_ext[1]) / m
    ds[5] = g + (-thrust * b3z + f_ext[2]) / m
    ds[6] = 0.5 * (qw * wx + qy * wz - qz * wy)
    ds[7] = 0.5 * (qw * wy + qz * wx - qx * wz)
    ds[8] = 0.5 * (qw * wz + qx * wy - qy * wx)
    ds[9] = -0.5 * (qx * wx + qy * wy + qz * wz)
    ds[10] = (mx - (jz - jy) * wy * wz) / jx
    ds[11] = (my - (jx - jz) * wz * wx) / jy
    ds[12] = (mz - (jy - jx) * wx * wy) / jz


@njit(cache=True)
def _step(
    s: np.ndarray,
    f_actual: np.ndarray,
    f_cmd: np.ndarray,
    f_ext: np.ndarray,
    p: np.ndarray,
    dt: float,
    substeps: int,
    f_max: float,
    tau: float,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Advance ``s`` by ``dt`` into ``out``; updates ``f_actual`` in place."""
    h = dt / substeps
    alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-h / tau)
    # RK4 in loops over preallocated stages: per element the very operations of
    # s + 0.5 h k1 ... and s + h/6 (k1 + 2 k2 + 2 k3 + k4), without a temporary array each
    half, sixth = 0.5 * h, h / 6.0
    k1, k2, k3, k4 = np.empty(13), np.empty(13), np.empty(13), np.empty(13)
    tmp = np.empty(13)
    out[:] = s
    s = out
    for _ in range(substeps):
        for i in range(4):
            target = min(f_max, max(0.0, f_cmd[i]))
            f_actual[i] += alpha * (target - f_actual[i])
        _derivative(s, f_actual, f_ext, p, k1)
        for i in range(13):
            tmp[i] = s[i] + half * k1[i]
        _derivative(tmp, f_actual, f_ext, p, k2)
        for i in range(13):
            tmp[i] = s[i] + half * k2[i]
        _derivative(tmp, f_actual, f_ext, p, k3)
        for i in range(13):
            tmp[i] = s[i] + h * k3[i]
        _derivative(tmp, f_actual, f_ext, p, k4)
        for i in range(13):
            s[i] = s[i] + sixth * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
        n = math.sqrt(s[6] ** 2 + s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
        for i in range(6, 10):
            s[i] /= n
        if s[2] >= 0.0 and s[5] >= 0.0:
            s[2] = 0.0
            s[3:6] = 0.0
            s[10:13] = 0.0


@njit(cache=True)
def world_to_body(q: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """R(q)^T, the world->body rotation, for q = [x, y, z, w]."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y + z * w)
    r[0, 2] = 2 * (x * z - y * w)
    r[1, 0] = 2 * (x * y - z * w)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z + x * w)
    r[2, 0] = 2 * (x * z + y * w)
    r[2, 1] = 2 * (y * z - x * w)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    return r


@njit(cache=True)
def resting(s: np.ndarray) -> bool:  # pragma: no cover - compiled
    """Whether the state ``s`` (13,) rests on the ground plane: at or below it and not
    moving (the contact model holds it there)."""
    return s[2] >= 0.0 and s[3] == 0.0 and s[4] == 0.0 and s[5] == 0.0


@njit(cache=True)
def _specific_force(
    s: np.ndarray, rotors: np.ndarray, f_ext: np.ndarray, mass: float, g: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    thrust = rotors[0] + rotors[1] + rotors[2] + rotors[3]
    rt = world_to_body(s[6:10])
    on_ground = resting(s)
    for i in range(3):
        if on_ground:
            out[i] = -g * rt[i, 2]
        else:
            out[i] = (rt[i, 0] * f_ext[0] + rt[i, 1] * f_ext[1] + rt[i, 2] * f_ext[2]) / mass
    if not on_ground:
        out[2] -= thrust / mass


class Thrusting(NamedTuple):
    """What the in-flight specific force is made of (:meth:`Vehicle.specific_force` off
    the ground and with no touchdown this step): the rotor thrusts applied [N] (4,),
    the external world-frame force [N] (3,), the mass [kg] and gravity [m/s^2]. A
    sensor model given one computes the specific force in its own compiled call."""

    rotors: np.ndarray
    f_ext: np.ndarray
    mass_kg: float
    gravity_m_s2: float


def specific_force_of(state: np.ndarray, thrusting: Thrusting) -> np.ndarray:
    """The specific force [m/s^2] (3,) body FRD of ``state`` (13,) under ``thrusting``."""
    out = np.empty(3)
    _specific_force(state, thrusting.rotors, thrusting.f_ext, thrusting.mass_kg,
                    thrusting.gravity_m_s2, out)  # fmt: skip
    return out


def as_float_array(values: np.ndarray) -> np.ndarray:
    """``values`` as a float64 array: itself if it is one (the hot path's case)."""
    if type(values) is not np.ndarray or values.dtype is not _FLOAT64:
        return np.asarray(values, dtype=float)
    return values


def hover_state(position_ned: np.ndarray | None = None) -> np.ndarray:
    """A 13-vector at rest, level, heading north, at ``position_ned`` (default origin)."""
    s = np.zeros(STATE_SIZE)
    if position_ned is not None:
        s[0:3] = position_ned
    s[9] = 1.0
    return s


class Vehicle:
    """Rigid-body quadrotor with rotor limits, optional motor lag and ground contact.

    Parameters
    ----------
    airframe : Airframe
        Mass, inertia, geometry and rotor limits.
    state : ndarray (13,), optional
        Initial ``[x, v, q(x, y, z, w), w]``, world NED / body FRD; default at
        rest on the ground at the origin.
    """

    def __init__(self, airframe: Airframe, state: np.ndarray | None = None) -> None:
        self._p = np.array(
            [
                airframe.mass_kg,
                airframe.jx_kgm2,
                airframe.jy_kgm2,
                airframe.jz_kgm2,
                airframe.arm_m,
                airframe.yaw_coeff_m,
                airframe.gravity_m_s2,
            ]
        )
        self._f_max = airframe.rotor_max_thrust_n
        self._mass, self._g = float(airframe.mass_kg), float(airframe.gravity_m_s2)
        self.mass_kg, self.gravity_m_s2 = self._mass, self._g
        self._tau = airframe.motor_tau_s
        self.state = hover_state() if state is None else np.array(state, dtype=float)
        if self.state.shape != (STATE_SIZE,):
            raise ValueError(f"state must have {STATE_SIZE} elements, got {self.state.shape}")
        self.rotor_thrusts = np.zeros(4)
        self._zero_force = np.zeros(3)
        #: what :func:`_step` takes beside the state and forces: ([m, jx, jy, jz, d, c, g],
        #: f_max [N], motor tau [s]) (``sim.world`` calls it with the sensors' kernel)
        self.figures = (self._p, self._f_max, self._tau)
        #: the touchdown deceleration [m/s^2, NED] of the last step (None: no touchdown)
        self.impact_m_s2: np.ndarray | None = None

    def step(
        self,
        rotor_cmd_n: np.ndarray,
        dt: float,
        f_ext_n: np.ndarray | None = None,
        substeps: int = 1,
    ) -> np.ndarray:
        """Advance by ``dt`` [s] under rotor thrust commands [N] and an external
        world-frame force [N]; returns the new state (also in :attr:`state`)."""
        force = self._zero_force if f_ext_n is None else f_ext_n
        new = np.empty(STATE_SIZE)
        old = self.state  # the kernel writes into ``new``: ``old`` stays as it was
        _step(
            old, self.rotor_thrusts, as_float_array(rotor_cmd_n), force,
            self._p, dt, substeps, self._f_max, self._tau, new,
        )  # fmt: skip
        self.stepped(old, new, dt)
        return new

    def stepped(self, old: np.ndarray, new: np.ndarray, dt: float) -> None:
        """Take ``new`` (13,), which :func:`_step` made from ``old`` over ``dt`` [s], as the
        state (the end of :meth:`step`, also for a caller that ran the kernel itself)."""
        self.state = new
        # a touchdown stops the vehicle within this step: the ground's impulse is an
        # acceleration (world NED) an accelerometer feels once, as a real one does.
        # In flight (z < 0) one comparison decides it: this is the hot path.
        self.impact_m_s2 = None
        if new[2] >= 0.0 and resting(new) and not resting(old):
            self.impact_m_s2 = -old[3:6] / dt

    @property
    def on_ground(self) -> bool:
        """Resting on the ground plane (held by the contact model)."""
        return bool(resting(self.state))

    def specific_force(self, f_ext_n: np.ndarray | None = None) -> np.ndarray:
        """What an ideal accelerometer reads now: R^T (a - g e3), body FRD [m/s^2].

        In flight that is (-F e3 + R^T f_ext) / m with the rotor thrusts being
        applied; resting on the ground the normal force makes it R^T (-g e3);
        on the step that touched down, plus the impact's deceleration.
        """
        out = np.empty(3)
        force = self._zero_force if f_ext_n is None else f_ext_n
        # plain floats: numba types a numpy scalar argument far slower than a float
        _specific_force(self.state, self.rotor_thrusts, force, self._mass, self._g, out)
        if self.impact_m_s2 is not None:  # the step that touched down
            out += world_to_body(self.state[6:10]) @ self.impact_m_s2
        return out

    def wrench(self, rotor_thrusts_n: np.ndarray) -> tuple[float, np.ndarray]:
        """Collective thrust [N] and body moment [N m] the rotors produce (clamped)."""
        f = np.clip(rotor_thrusts_n, 0.0, self._f_max)
        d, c = self._p[4], self._p[5]
        moment = np.array([d * (f[3] - f[1]), d * (f[0] - f[2]), c * (-f[0] + f[1] - f[2] + f[3])])
        return float(f.sum()), moment
