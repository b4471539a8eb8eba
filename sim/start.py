"""Where a scripted flight releases the vehicle: on its reference, with seeded offsets."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from mavcontract.presets import InitialOffsets
from mavcontract.trajectory import Trajectory

__all__ = ["release_state"]


def release_state(
    traj: Trajectory, offsets: InitialOffsets, rng: np.random.Generator
) -> np.ndarray:
    """State 13-vector (x NED [m], v NED [m/s], q [x, y, z, w], w FRD [rad/s]) on the
    reference at t = 0 with its velocity, level, plus seeded position and attitude
    offsets (std deviations ``offsets``); drawn in the order position, then roll,
    pitch, yaw, so a seed always gives the same start."""
    ref = traj.sample(0.0)
    s = np.zeros(13)
    s[0:3] = ref.x + rng.normal(0.0, offsets.position_m, 3)
    s[3:6] = ref.x_dot
    roll, pitch, yaw = rng.normal(0.0, offsets.attitude_rad, 3)
    s[6:10] = Rotation.from_euler("ZYX", [ref.yaw + yaw, pitch, roll]).as_quat()
    return s
