"""Flight metrics of the paper (Sec. 3.2): tracking RMSE and rotor energy.

The energy formula (Eq. 43) lives in :mod:`mavcontract.energy` (the autopilot
streams it too); it is re-exported here.
"""

from __future__ import annotations

import numpy as np

from mavcontract.energy import hover_power_w, rotor_power_w

__all__ = ["hover_power_w", "rmse", "rotor_power_w"]


def rmse(x: np.ndarray, x_ref: np.ndarray) -> float:
    """Root mean square of the position error |x - x_ref| [m] over (N, 3) samples."""
    if len(x) == 0:
        return float("nan")
    return float(np.sqrt(np.mean(np.sum((x - x_ref) ** 2, axis=1))))
