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
from mavcontract.presets import EulerGains, VehicleParams

__all__ = ["EulerPD"]

#: a NamedTuple built without its Python-level ``__new__`` (the same tuple, cheaper)
_new = tuple.__new__

NAME = "euler"


@njit(cache=True)
def _wrap(a: float) -> float:  # pragma: no cover - compiled
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True)
def euler_pd_step(
    s: np.ndarray, r: np.ndarray, k: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """One step on a State vector ``s`` (13,) and Reference vector ``r`` (14,).

    ``k`` = [kp_xy, kp_z, kd_xy, kd_z, kp_att, kd_att, kp_yaw, kd_yaw, max_tilt,
    tilt_comp, Jx, Jy, Jz, m, g]. Writes ``out`` = [thrust N, moment FRD (3) N m].
    """
    qx, qy, qz, qw = s[6], s[7], s[8], s[9]
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sinp = min(1.0, max(-1.0, 2.0 * (qw * qy - qz * qx)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    mass, g = k[13], k[14]

    an = r[6] + k[0] * (r[0] - s[0]) + k[2] * (r[3] - s[3])
    ae = r[7] + k[0] * (r[1] - s[1]) + k[2] * (r[4] - s[4])
    adn = r[8] + k[1] * (r[2] - s[2]) + k[3] * (r[5] - s[5])
    cy, sy = math.cos(yaw), math.sin(yaw)
    a_fwd = cy * an + sy * ae
    a_right = -sy * an + cy * ae
    max_tilt = k[8]
    pitch_d = min(max_tilt, max(-max_tilt, -a_fwd / g))
    roll_d = min(max_tilt, max(-max_tilt, a_right / g))

    thrust = mass * (g - adn)
    if k[9] > 0.5:
        thrust /= max(0.2, math.cos(roll) * math.cos(pitch))
    out[0] = max(0.0, thrust)
    out[1] = k[10] * (k[4] * (roll_d - roll) - k[5] * s[10])
    out[2] = k[11] * (k[4] * (pitch_d - pitch) - k[5] * s[11])
    out[3] = k[12] * (k[6] * _wrap(r[12] - yaw) + k[7] * (r[13] - s[12]))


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
                vehicle.jx_kgm2,
                vehicle.jy_kgm2,
                vehicle.jz_kgm2,
                vehicle.mass_kg,
                vehicle.gravity_m_s2,
            ]
        )
        #: the gain and airframe vector its step kernel takes (``k``)
        self.gains = self._k

    def reset(self) -> None:
        """Nothing to clear (PD, no integrators)."""

    def update(self, t: float, state: State, ref: Reference) -> Command:
        """Thrust and moment for ``state`` to follow ``ref`` (``t`` [s] unused: time-invariant)."""
        out = np.empty(4)
        euler_pd_step(state.vector, ref.vector, self._k, out)
        return _new(Command, (out.item(0), out[1:4], NAME))  # Command(...), every step
