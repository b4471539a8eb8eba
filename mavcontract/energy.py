"""Rotor power and energy (paper Sec. 3.2, Eq. 43 with the square root the printed text drops).

    E = integral sum_i tau_i omega_i dt,   omega_i = sqrt(f_i / k_f),   tau_i = c f_i

so each rotor draws c f^1.5 / sqrt(k_f) watts. Hovering costs at least
4 c (m g / 4)^1.5 / sqrt(k_f) W: the physical floor every energy is compared to.
The autopilot integrates it over its rotor commands (telemetry ``E_J``); the
in-process simulation over the applied thrusts (``sim.metrics``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = ["hover_power_w", "rotor_power_w", "step_power_w"]


def rotor_power_w(rotor_thrusts_n: np.ndarray, yaw_coeff_m: float, k_f: float) -> np.ndarray:
    """Mechanical power [W] summed over rotors, for thrusts (..., 4) [N]."""
    f = np.clip(rotor_thrusts_n, 0.0, None)
    return np.sum(yaw_coeff_m * f * np.sqrt(f / k_f), axis=-1)


def step_power_w(rotor_thrusts_n: Sequence[float], yaw_coeff_m: float, k_f: float) -> float:
    """:func:`rotor_power_w` of one step's thrusts [N], in plain floats: the autopilot
    integrates it every control step, where numpy's per-call cost would dominate."""
    return sum(yaw_coeff_m * f * math.sqrt(f / k_f) for f in rotor_thrusts_n if f > 0.0)


def hover_power_w(weight_n: float, yaw_coeff_m: float, k_f: float) -> float:
    """Power [W] of four rotors sharing the weight [N] equally: the energy floor rate."""
    return float(rotor_power_w(np.full(4, weight_n / 4.0), yaw_coeff_m, k_f))
