"""A control law of one's own: PD on position, thrust vector, PD on the tilt.

Fly it: ``sim run T2 --law examples.my_law:MyLaw`` (from the repository root),
``sim reproduce table8 --law examples.my_law:MyLaw --law switched``, or as the
Euler side of the switched pair: ``sim run T2 --euler-law examples.my_law:MyLaw``.
Frames: world NED, body FRD; units SI (see README, "Bring your own law").
"""

import numpy as np

from autopilot.control.types import Command, Reference, State
from mavcontract.presets import Preset


class MyLaw:
    name = "my_law"

    def __init__(self, preset: Preset) -> None:
        v = preset.vehicle
        self.m, self.g = v.mass_kg, v.gravity_m_s2
        self.J = np.array([v.jx_kgm2, v.jy_kgm2, v.jz_kgm2])

    def reset(self) -> None:
        """No integrators to clear."""

    def update(self, t: float, state: State, ref: Reference) -> Command:
        a = ref.x_ddot + 4.0 * (ref.x - state.x) + 3.0 * (ref.x_dot - state.v)  # NED [m/s^2]
        f = self.m * (np.array([0.0, 0.0, self.g]) - a)  # wanted thrust vector, world NED [N]
        roll, pitch, yaw = state.euler()
        c, s = np.cos(yaw), np.sin(yaw)
        fwd, right = c * f[0] + s * f[1], -s * f[0] + c * f[1]  # heading frame
        want = np.array([np.arctan2(-right, f[2]), np.arctan2(fwd, f[2]), ref.yaw])
        err = want - np.array([roll, pitch, yaw])
        err[2] = (err[2] + np.pi) % (2.0 * np.pi) - np.pi
        moment = self.J * (60.0 * err - 14.0 * state.w)  # body FRD [N m]
        return Command(float(np.linalg.norm(f)), moment, self.name)
