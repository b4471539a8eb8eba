"""The simulated flight battery: drained by the power the rotors draw.

Per rotor, ideal induced power from momentum theory over a figure of merit,
``P_i = f_i^1.5 / sqrt(2 rho A) / FM`` [W] (``f_i`` thrust [N], ``A`` rotor
disc area [m^2]), plus a constant avionics load. The charge is the energy
left over the capacity; the pack voltage is linear in the charge between the
empty and full cell voltages. Parameters: :class:`mavcontract.presets.BatteryParams`
(data only; this module knows only physics).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from mavcontract.presets import BatteryParams

__all__ = ["Battery"]


class Battery:
    """Energy bookkeeping of one pack.

    Parameters
    ----------
    prm : BatteryParams
    capacity_wh : float, optional
        Overrides ``prm.capacity_wh`` (tests: a small pack empties in seconds).
    """

    def __init__(self, prm: BatteryParams, capacity_wh: float | None = None) -> None:
        self.prm = prm
        self.capacity_j = 3600.0 * (prm.capacity_wh if capacity_wh is None else capacity_wh)
        area = math.pi * prm.rotor_radius_m**2
        self._k = 1.0 / (math.sqrt(2.0 * prm.air_density_kg_m3 * area) * prm.figure_of_merit)
        self.used_j = 0.0
        self.power_w = 0.0

    def rotor_power_w(self, rotor_thrusts_n: np.ndarray) -> float:
        """Electrical power [W] the rotors draw at these thrusts [N] (4,); plain floats,
        as numpy's per-call cost would dominate a step of the vehicle process."""
        thrusts = np.asarray(rotor_thrusts_n, dtype=float).tolist()
        return self._k * sum(f**1.5 for f in thrusts if f > 0.0)

    def drain(self, rotor_thrusts_n: np.ndarray, dt: float, armed: bool) -> None:
        """Spend ``dt`` [s] at these rotor thrusts (rotors draw nothing disarmed)."""
        self.power_w = self.prm.avionics_w + (self.rotor_power_w(rotor_thrusts_n) if armed else 0.0)
        self.used_j = min(self.capacity_j, self.used_j + self.power_w * dt)

    @property
    def remaining(self) -> float:
        """Charge left, a fraction in [0, 1]."""
        return max(0.0, 1.0 - self.used_j / self.capacity_j)

    @property
    def voltage_v(self) -> float:
        """Pack voltage [V]."""
        p = self.prm
        return p.cells * (p.cell_empty_v + (p.cell_full_v - p.cell_empty_v) * self.remaining)

    @property
    def current_a(self) -> float:
        """Current drawn now [A]."""
        return self.power_w / self.voltage_v
