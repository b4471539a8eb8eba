"""Smooth scalar profiles with closed-form derivatives, for building references.

A :class:`Blend` goes from one value to another through quintic smoothsteps
(continuous up to the second derivative, bounded third); :class:`Integral`
is its running integral, also in closed form. Both evaluate arrays of time.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Blend", "Integral", "Step", "smoothstep"]

Derivs = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def smoothstep(u: np.ndarray) -> Derivs:
    """S(u) = 10u^3 - 15u^4 + 6u^5 on [0, 1] (0 before, 1 after) and d/du, d2, d3."""
    inside = (u > 0.0) & (u < 1.0)
    uc = np.clip(u, 0.0, 1.0)
    s = uc**3 * (10.0 - 15.0 * uc + 6.0 * uc**2)
    d1 = np.where(inside, 30.0 * uc**2 * (1.0 - uc) ** 2, 0.0)
    d2 = np.where(inside, 60.0 * uc * (1.0 - uc) * (1.0 - 2.0 * uc), 0.0)
    d3 = np.where(inside, 60.0 * (1.0 - 6.0 * uc + 6.0 * uc**2), 0.0)
    return s, d1, d2, d3


def _smoothstep_integral(u: np.ndarray) -> np.ndarray:
    """Integral of S from 0 to u (0 before, u - 1/2 after)."""
    uc = np.clip(u, 0.0, 1.0)
    inside = uc**4 * (2.5 - 3.0 * uc + uc**2)
    return np.where(u > 1.0, u - 0.5, inside)


@dataclass(frozen=True)
class Step:
    """A change of ``delta`` spread over [start_s, start_s + duration_s]."""

    start_s: float
    duration_s: float
    delta: float


@dataclass(frozen=True)
class Blend:
    """``initial`` plus smooth steps: value and its first three time derivatives."""

    initial: float
    steps: tuple[Step, ...] = ()

    def eval(self, t: np.ndarray) -> Derivs:
        v = np.full_like(t, self.initial, dtype=float)
        d1 = np.zeros_like(v)
        d2 = np.zeros_like(v)
        d3 = np.zeros_like(v)
        for st in self.steps:
            s, s1, s2, s3 = smoothstep((t - st.start_s) / st.duration_s)
            tau = st.duration_s
            v = v + st.delta * s
            d1 = d1 + st.delta * s1 / tau
            d2 = d2 + st.delta * s2 / tau**2
            d3 = d3 + st.delta * s3 / tau**3
        return v, d1, d2, d3


@dataclass(frozen=True)
class Integral:
    """``initial + integral_0^t rate(t') dt'`` of a :class:`Blend` rate."""

    initial: float
    rate: Blend

    def eval(self, t: np.ndarray) -> Derivs:
        value = self.initial + self.rate.initial * t
        for st in self.rate.steps:
            u = (t - st.start_s) / st.duration_s
            value = value + st.delta * st.duration_s * _smoothstep_integral(u)
        r, r1, r2, _ = self.rate.eval(t)
        return value, r, r1, r2
