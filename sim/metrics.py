"""Flight metrics of the paper (Sec. 3.2): tracking RMSE and rotor energy.

Energy (Eq. 43 with the square root the printed text drops)::

    E = integral sum_i tau_i omega_i dt,   omega_i = sqrt(f_i / k_f),   tau_i = c f_i

so each rotor draws c f^1.5 / sqrt(k_f) watts. Hovering costs at least
4 c (m g / 4)^1.5 / sqrt(k_f) W: the physical floor every energy is compared to.
"""

from __future__ import annotations

import numpy as np

__all__ = ["hover_power_w", "rmse", "rotor_power_w"]


def rmse(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Root mean square of the position error |x - x_ref| [m] over (N, 3) samples."""
    if len(x) == 0:
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((x - x_ref) ** 2, axis=1))))


def rotor_power_w(rotor_thrusts_n: np.ndarray, yaw_coeff_m: float, k_f: float) -> np.ndarray:
    """Mechanical power [W] summed over rotors, for thrusts (..., 4) [N]."""
    f = np.clip(rotor_thrusts_n, 0.0, None)
    return np.sum(yaw_coeff_m * f * np.sqrt(f / k_f), axis=-1)


def hover_power_w(weight_n: float, yaw_coeff_m: float, k_f: float) -> float:
    """Power [W] of four rotors sharing the weight [N] equally: the energy floor rate."""
    return float(rotor_power_w(np.full(4, weight_n / 4.0), yaw_coeff_m, k_f))
