"""External forces on the vehicle: the gusts of the paper's scenarios.

T3 (Table 7): F_wind = [0, 2.5 sin(2 pi t), 0] N in the paper's (x, y, z)
frame, i.e. along ENU y = north, so along NED x here.
This module knows only physics: it imports nothing from the autopilot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

__all__ = ["SCENARIO_WIND", "Gust", "gust_force", "wind_for"]


@njit(cache=True)
def gust_force(
    amplitude: float, frequency: float, phase: float, axis: np.ndarray, t: float, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """``out`` = ``amplitude sin(2 pi frequency t + phase) axis`` (:meth:`Gust.force`, and
    the compiled flight stretch's)."""
    a = amplitude * math.sin(2.0 * math.pi * frequency * t + phase)
    for i in range(3):
        out[i] = a * axis[i]


@dataclass(frozen=True)
class Gust:
    """Sinusoidal force ``amplitude sin(2 pi f t + phase)`` along a world NED axis."""

    amplitude_n: float
    frequency_hz: float
    phase_rad: float = 0.0
    axis_ned: tuple[float, float, float] = (1.0, 0.0, 0.0)
    _axis: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "_axis", np.asarray(self.axis_ned, dtype=float))

    def force(self, t: float) -> np.ndarray:
        """World NED force [N] at time ``t`` [s]."""
        out = np.empty(3)
        gust_force(self.amplitude_n, self.frequency_hz, self.phase_rad, self._axis, t, out)
        return out

    def figures(self) -> tuple[float, float, float, np.ndarray]:
        """:func:`gust_force`'s amplitude [N], frequency [Hz], phase [rad] and axis (3,)
        (the array itself: read only)."""
        return self.amplitude_n, self.frequency_hz, self.phase_rad, self._axis


T3_GUST = Gust(amplitude_n=2.5, frequency_hz=1.0, axis_ned=(1.0, 0.0, 0.0))

#: scenario name -> its disturbance (absent: calm air)
SCENARIO_WIND: dict[str, Gust] = {"T3": T3_GUST, "T3F": T3_GUST}


def wind_for(scenario: str, phase_rad: float = 0.0) -> Gust | None:
    """The gust of ``scenario`` (``None`` for calm air), optionally phase-shifted."""
    gust = SCENARIO_WIND.get(scenario.upper())
    if gust is None or phase_rad == 0.0:
        return gust
    return Gust(gust.amplitude_n, gust.frequency_hz, phase_rad, gust.axis_ned)
