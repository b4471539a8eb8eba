"""The trajectory measurement noise of the paper's Table 9 scenario (Sec. 4.3).

The paper adds noise to what the proactive layer *measures* of the trajectory
("trajectory measurement noise", sigma = 0.15 m/s^2, sustained; and a burst of
"high-frequency jerk noise" at 6.5-7.0 s) while the vehicle flies the clean
path. It gives no spectrum. Ours, stated once here:

- sustained: each NED axis of the measured reference acceleration carries a
  first-order Gauss-Markov error with standard deviation ``sigma_m_s2`` and
  correlation time ``correlation_s`` (sensor noise is band-limited; white
  noise of 0.15 m/s^2 at 100 Hz would put the jerk index, a third
  difference, permanently over any threshold);
- burst: from ``burst_start_s`` to ``burst_end_s`` white acceleration noise of
  ``burst_sigma_m_s2`` per axis and sample is added on top (its jerk, a
  difference over one 10 ms step, is the "high-frequency jerk noise").

The supervisor differentiates positions, so the acceleration error is turned
into position offsets whose second backward difference is exactly that error
(a double cumulative sum times Ts^2): the proactive layer then sees the
reference acceleration plus the noise, and nothing else changes. The seeds
drive both parts (``numpy.random.Generator``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["TABLE9_NOISE", "MeasurementNoise"]


@dataclass(frozen=True)
class MeasurementNoise:
    """Noise on the reference the supervisor measures (all per NED axis)."""

    sigma_m_s2: float = 0.15  # Sec. 4.3: sustained noise sigma
    correlation_s: float = 0.2  # ours: the paper gives no bandwidth
    burst_start_s: float = 6.5  # Table 9
    burst_end_s: float = 7.0  # Table 9
    burst_sigma_m_s2: float = 0.15  # ours: the paper's "amplitude 0.15-0.13" read as sigma

    def acceleration(self, n: int, ts_s: float, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) acceleration errors [m/s^2] at t_k = k ts_s."""
        phi = math.exp(-ts_s / self.correlation_s)
        drive = rng.normal(0.0, self.sigma_m_s2 * math.sqrt(1.0 - phi * phi), (n, 3))
        err = np.empty((n, 3))
        last = rng.normal(0.0, self.sigma_m_s2, 3)  # stationary from the first sample
        for k in range(n):
            last = phi * last + drive[k]
            err[k] = last
        t = np.arange(n) * ts_s
        burst = (t >= self.burst_start_s) & (t < self.burst_end_s)
        err[burst] += rng.normal(0.0, self.burst_sigma_m_s2, (int(burst.sum()), 3))
        return err

    def position_offsets(self, n: int, ts_s: float, rng: np.random.Generator) -> np.ndarray:
        """(n, 3) NED position offsets [m] whose second difference / Ts^2 is
        :meth:`acceleration`: what to add to the reference the supervisor sees."""
        acc = self.acceleration(n, ts_s, rng)
        return ts_s * ts_s * np.cumsum(np.cumsum(acc, axis=0), axis=0)


#: the scenario of Table 9 / Sec. 4.3
TABLE9_NOISE = MeasurementNoise()
