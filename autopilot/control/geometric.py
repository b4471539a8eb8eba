"""Geometric tracking control on SE(3) (Lee, Leok, McClamroch 2010; paper Sec. 2.3).

World NED, body FRD, thrust along -b3 (so ``m dv/dt = m g e3 - F R e3``)::

    e_x = x - x_d,  e_v = v - v_d
    A   = -k_x e_x - k_v e_v - m g e3 + m a_d,   b3_d = -A / |A|,   F = -A . R e3
    b2_d = b3_d x b1_c / |.|,  b1_d = b2_d x b3_d,  R_d = [b1_d b2_d b3_d]
    e_R = 1/2 vee(R_d^T R - R^T R_d),  e_w = w - R^T R_d w_d
    M   = -k_R e_R - k_w e_w + w x J w - J (hat(w) R^T R_d w_d - R^T R_d dw_d)

The desired rate w_d comes from the reference jerk by differential flatness
(feed-forward part only, A_dot ~ m j_d), limited to the vehicle's maximum
rate; dw_d is taken as zero. With ``per_unit_mass`` the position gains are
multiplied by the mass.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from autopilot.control.rotation import hat, quat_to_rot, vee
from autopilot.control.types import Command, Reference, State
from mavcontract.presets import GeometricGains, VehicleParams

__all__ = ["GeometricSE3"]

#: a NamedTuple built without its Python-level ``__new__`` (the same tuple, cheaper)
_new = tuple.__new__

NAME = "geometric"


@njit(cache=True)
def _unit(v: np.ndarray, fallback: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    n = math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2)
    if n < 1e-9:
        return fallback.copy()
    return v / n


@njit(cache=True)
def geometric_step(
    s: np.ndarray, ref: np.ndarray, k: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """One step on a State vector ``s`` (13,) and Reference vector ``ref`` (14,).

    ``k`` = [k_x, k_v, k_R, k_w, max_rate, Jx, Jy, Jz, m, g] (position gains
    already in force units). Writes ``out`` = [thrust N, moment FRD (3) N m].
    """
    x, v, q, w = s[0:3], s[3:6], s[6:10], s[10:13]
    xd, vd, ad, jd = ref[0:3], ref[3:6], ref[6:9], ref[9:12]
    yaw_d, yaw_dot_d = ref[12], ref[13]
    inertia, mass, g = k[5:8], k[8], k[9]
    r = quat_to_rot(q)
    e3 = np.array([0.0, 0.0, 1.0])
    a = -k[0] * (x - xd) - k[1] * (v - vd) - mass * g * e3 + mass * ad
    b3 = r[:, 2].copy()
    b3d = _unit(-a, b3)
    thrust = max(0.0, -(a[0] * b3[0] + a[1] * b3[1] + a[2] * b3[2]))

    b1c = np.array([math.cos(yaw_d), math.sin(yaw_d), 0.0])
    b2d = _unit(np.cross(b3d, b1c), r[:, 1].copy())
    b1d = np.cross(b2d, b3d)
    rd = np.empty((3, 3))
    rd[:, 0] = b1d
    rd[:, 1] = b2d
    rd[:, 2] = b3d

    # Flatness feed-forward: d/dt(-A/|A|) with A_dot = m j_d.
    na = math.sqrt(a[0] ** 2 + a[1] ** 2 + a[2] ** 2)
    wd = np.zeros(3)
    if na > 1e-6:
        a_dot = mass * jd
        b3d_dot = -(a_dot - b3d * (b3d[0] * a_dot[0] + b3d[1] * a_dot[1] + b3d[2] * a_dot[2])) / na
        w_world = np.cross(b3d, b3d_dot)
        wd = rd.T @ w_world
        wd[2] += yaw_dot_d * b3d[2]
        nwd = math.sqrt(wd[0] ** 2 + wd[1] ** 2 + wd[2] ** 2)
        if nwd > k[4]:
            wd *= k[4] / nwd

    e_r = 0.5 * vee(rd.T @ r - r.T @ rd)
    rtrd = r.T @ rd
    wd_body = rtrd @ wd
    e_w = w - wd_body
    jw = inertia * w
    moment = -k[2] * e_r - k[3] * e_w + np.cross(w, jw) - inertia * (hat(w) @ wd_body)
    out[0] = thrust
    out[1:4] = moment


class GeometricSE3:
    """Lee's SE(3) tracking law; stateless, so :meth:`reset` has nothing to clear."""

    name = NAME

    def __init__(self, gains: GeometricGains, vehicle: VehicleParams) -> None:
        scale = vehicle.mass_kg if gains.per_unit_mass else 1.0
        self._k = np.array(
            [
                gains.kx * scale,
                gains.kv * scale,
                gains.kr,
                gains.kw,
                vehicle.max_rate_rad_s,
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
        """Nothing to clear (no integral terms)."""

    def update(self, t: float, state: State, ref: Reference) -> Command:
        """Thrust and moment for ``state`` to follow ``ref`` (``t`` [s] unused: time-invariant)."""
        out = np.empty(4)
        geometric_step(state.vector, ref.vector, self._k, out)
        return _new(Command, (out.item(0), out[1:4], NAME))  # Command(...), every step
