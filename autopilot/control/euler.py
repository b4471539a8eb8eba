"""Cascaded PD on Euler angles (paper Sec. 2.2), the law for gentle flight.

Outer loop (position, acceleration level, world NED)::

    a_cmd = a_d + Kp (x_d - x) + Kd (v_d - v)
    theta_d = -a_fwd / g,  phi_d = a_right / g          (small-angle inversion)
    F = m (g - a_cmd_down)   [/ (cos phi cos theta) if tilt_compensation]

Inner loop (attitude, per unit inertia, Eq. 11: Euler rates ~ body rates)::

    M = J (kp (eta_d - eta) - kd Omega),  yaw: kp_yaw e_psi + kd_yaw (psi_dot_d - r)

The attitude set-point derivative is taken as zero (the paper gives no
formula for it); tilt set-points are limited to ``max_tilt_rad``.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.control.types import Command, Reference, State
from autopilot.params import EulerGains, VehicleParams

__all__ = ["EulerPD"]

NAME = "euler"


@njit(cache=True)
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def euler_pd_step(
    x: np.ndarray,
    v: np.ndarray,
    q: np.ndarray,
    w: np.ndarray,
    xd: np.ndarray,
    vd: np.ndarray,
    ad: np.ndarray,
    yaw_d: float,
    yaw_dot_d: float,
    k: np.ndarray,
    inertia: np.ndarray,
    mass: float,
    g: float,
) -> tuple[float, np.ndarray]:  # pragma: no cover - compiled
    """One step; ``k`` = [kp_xy, kp_z, kd_xy, kd_z, kp_att, kd_att, kp_yaw, kd_yaw,
    max_tilt, tilt_comp]. Returns (thrust [N], moment FRD [N m])."""
    qx, qy, qz, qw = q[0], q[1], q[2], q[3]
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sinp = min(1.0, max(-1.0, 2.0 * (qw * qy - qz * qx)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))

    an = ad[0] + k[0] * (xd[0] - x[0]) + k[2] * (vd[0] - v[0])
    ae = ad[1] + k[0] * (xd[1] - x[1]) + k[2] * (vd[1] - v[1])
    adn = ad[2] + k[1] * (xd[2] - x[2]) + k[3] * (vd[2] - v[2])
    cy, sy = math.cos(yaw), math.sin(yaw)
    a_fwd = cy * an + sy * ae
    a_right = -sy * an + cy * ae
    max_tilt = k[8]
    pitch_d = min(max_tilt, max(-max_tilt, -a_fwd / g))
    roll_d = min(max_tilt, max(-max_tilt, a_right / g))

    thrust = mass * (g - adn)
    if k[9] > 0.5:
        thrust /= max(0.2, math.cos(roll) * math.cos(pitch))
    thrust = max(0.0, thrust)

    m = np.empty(3)
    m[0] = inertia[0] * (k[4] * (roll_d - roll) - k[5] * w[0])
    m[1] = inertia[1] * (k[4] * (pitch_d - pitch) - k[5] * w[1])
    m[2] = inertia[2] * (k[6] * _wrap(yaw_d - yaw) + k[7] * (yaw_dot_d - w[2]))
    return thrust, m


class EulerPD:
    """Cascaded Euler-angle PD law; stateless, so :meth:`reset` has nothing to clear."""

    name = NAME

    def __init__(self, gains: EulerGains, vehicle: VehicleParams) -> None:
        self._k = np.array(
            [
                gains.kp_xy,
                gains.kp_z,
                gains.kd_xy,
                gains.kd_z,
                gains.kp_att,
                gains.kd_att,
                gains.kp_yaw,
                gains.kd_yaw,
                gains.max_tilt_rad,
                1.0 if gains.tilt_compensation else 0.0,
            ]
        )
        self._inertia = np.array([vehicle.jx_kgm2, vehicle.jy_kgm2, vehicle.jz_kgm2])
        self._mass = vehicle.mass_kg
        self._g = vehicle.gravity_m_s2

    def reset(self) -> None:
        """Nothing to clear (PD, no integrators)."""

    def update(self, t: float, state: State, ref: Reference) -> Command:
        """Thrust and moment for ``state`` to follow ``ref`` (``t`` [s] unused: time-invariant)."""
        thrust, moment = euler_pd_step(
            state.x, state.v, state.q, state.w, ref.x, ref.x_dot, ref.x_ddot,
            ref.yaw, ref.yaw_dot, self._k, self._inertia, self._mass, self._g,
        )  # fmt: skip
        return Command(thrust, moment, NAME)
