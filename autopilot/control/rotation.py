"""SO(3) helpers for the laws: quaternion <-> rotation matrix, hat/vee, Euler angles.

Quaternions are scalar-last ``[x, y, z, w]``, body->world. Euler angles are
ZYX (yaw, pitch, roll), the aerospace convention PX4 and MAVLink ATTITUDE use.
The functions are numba-compiled so the laws can call them inside their own
compiled kernels; they also work from plain Python.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "euler_to_quat",
    "hat",
    "quat_from_rotvec",
    "quat_multiply",
    "quat_to_euler",
    "quat_to_rot",
    "rot_to_quat",
    "vee",
]


@njit(cache=True)
def quat_to_rot(q: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Rotation matrix (3, 3) of the unit quaternion ``q = [x, y, z, w]``."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    r = np.empty((3, 3))
    r[0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[0, 1] = 2.0 * (x * y - z * w)
    r[0, 2] = 2.0 * (x * z + y * w)
    r[1, 0] = 2.0 * (x * y + z * w)
    r[1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[1, 2] = 2.0 * (y * z - x * w)
    r[2, 0] = 2.0 * (x * z - y * w)
    r[2, 1] = 2.0 * (y * z + x * w)
    r[2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


@njit(cache=True)
def rot_to_quat(r: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Unit quaternion ``[x, y, z, w]`` (w >= 0) of a rotation matrix (Shepperd's method)."""
    q = np.empty(4)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q[3] = 0.25 * s
        q[0] = (r[2, 1] - r[1, 2]) / s
        q[1] = (r[0, 2] - r[2, 0]) / s
        q[2] = (r[1, 0] - r[0, 1]) / s
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q[3] = (r[2, 1] - r[1, 2]) / s
        q[0] = 0.25 * s
        q[1] = (r[0, 1] + r[1, 0]) / s
        q[2] = (r[0, 2] + r[2, 0]) / s
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q[3] = (r[0, 2] - r[2, 0]) / s
        q[0] = (r[0, 1] + r[1, 0]) / s
        q[1] = 0.25 * s
        q[2] = (r[1, 2] + r[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q[3] = (r[1, 0] - r[0, 1]) / s
        q[0] = (r[0, 2] + r[2, 0]) / s
        q[1] = (r[1, 2] + r[2, 1]) / s
        q[2] = 0.25 * s
    if q[3] < 0.0:
        q *= -1.0
    return q / math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2 + q[3] ** 2)


@njit(cache=True)
def hat(v: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Skew-symmetric matrix with ``hat(a) @ b == cross(a, b)``."""
    m = np.zeros((3, 3))
    m[0, 1] = -v[2]
    m[0, 2] = v[1]
    m[1, 0] = v[2]
    m[1, 2] = -v[0]
    m[2, 0] = -v[1]
    m[2, 1] = v[0]
    return m


@njit(cache=True)
def vee(m: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Inverse of :func:`hat` for a skew-symmetric matrix."""
    out = np.empty(3)
    out[0] = m[2, 1]
    out[1] = m[0, 2]
    out[2] = m[1, 0]
    return out


@njit(cache=True)
def quat_to_euler(q: np.ndarray) -> tuple[float, float, float]:  # pragma: no cover - compiled
    """Roll, pitch, yaw [rad] (ZYX) of ``q = [x, y, z, w]``."""
    x, y, z, w = q[0], q[1], q[2], q[3]
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = 2.0 * (w * y - z * x)
    pitch = math.asin(max(-1.0, min(1.0, sinp)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion ``[x, y, z, w]`` of ZYX Euler angles [rad]."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


@njit(cache=True)
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Hamilton product a (x) b of scalar-last quaternions (R(a b) = R(a) R(b))."""
    ax, ay, az, aw = a[0], a[1], a[2], a[3]
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out = np.empty(4)
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz
    return out


@njit(cache=True)
def quat_from_rotvec(phi: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """Unit quaternion [x, y, z, w] of the rotation vector ``phi`` [rad]."""
    angle = math.sqrt(phi[0] ** 2 + phi[1] ** 2 + phi[2] ** 2)
    out = np.empty(4)
    if angle < 1e-12:
        out[0:3] = 0.5 * phi
        out[3] = 1.0
    else:
        s = math.sin(0.5 * angle) / angle
        out[0:3] = s * phi
        out[3] = math.cos(0.5 * angle)
    return out / math.sqrt(out[0] ** 2 + out[1] ** 2 + out[2] ** 2 + out[3] ** 2)
