"""Path building blocks: sums of sinusoids, piecewise segments, speed/heading profiles."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mavcontract.trajectory.base import Kinematics, Trajectory
from mavcontract.trajectory.profiles import Blend, Integral

__all__ = ["Piecewise", "ProfilePath", "SinusoidAxis", "SinusoidPath"]


@dataclass(frozen=True)
class SinusoidAxis:
    """``offset + rate t + sum_k amp_k sin(omega_k t + phase_k)`` (one axis)."""

    offset: float = 0.0
    rate: float = 0.0
    terms: tuple[tuple[float, float, float], ...] = ()  # (amp, omega [rad/s], phase [rad])

    def eval(self, t: np.ndarray) -> tuple[np.ndarray, ...]:
        p = self.offset + self.rate * t
        v = np.full_like(t, self.rate, dtype=float)
        a = np.zeros_like(v)
        j = np.zeros_like(v)
        for amp, om, ph in self.terms:
            arg = om * t + ph
            s, c = np.sin(arg), np.cos(arg)
            p = p + amp * s
            v = v + amp * om * c
            a = a - amp * om**2 * s
            j = j - amp * om**3 * c
        return p, v, a, j


def _stack(axes: Sequence[tuple[np.ndarray, ...]]) -> Kinematics:
    return tuple(np.stack([ax[i] for ax in axes], axis=1) for i in range(4))  # type: ignore[return-value]


@dataclass(frozen=True)
class SinusoidPath:
    """Three :class:`SinusoidAxis` (ENU) of local time."""

    x: SinusoidAxis
    y: SinusoidAxis
    z: SinusoidAxis

    def eval_enu(self, t: np.ndarray) -> Kinematics:
        return _stack([self.x.eval(t), self.y.eval(t), self.z.eval(t)])


class Piecewise(Trajectory):
    """Segments, each a path of local time ``t - start``; no smoothing at the joins."""

    def __init__(
        self,
        name: str,
        description: str,
        duration_s: float,
        segments: Sequence[tuple[float, SinusoidPath]],
    ) -> None:
        self.name, self.description, self.duration_s = name, description, duration_s
        self._segments = sorted(segments, key=lambda s: s[0])

    def eval_enu(self, t: np.ndarray) -> Kinematics:
        t = np.asarray(t, dtype=float)
        out = [np.zeros((t.size, 3)) for _ in range(4)]
        starts = [s for s, _ in self._segments]
        index = np.searchsorted(starts, t, side="right") - 1
        index = np.clip(index, 0, len(starts) - 1)
        for i, (start, path) in enumerate(self._segments):
            mask = index == i
            if mask.any():
                for o, part in zip(out, path.eval_enu(t[mask] - start), strict=True):
                    o[mask] = part
        return out[0], out[1], out[2], out[3]


class ProfilePath(Trajectory):
    """Flight at ground speed ``speed`` [m/s] on heading ``heading`` [rad, ENU,
    0 = east, counter-clockwise], altitude ``z`` [m, up], from ``start`` (x, y).

    Velocity, acceleration and jerk are closed-form; the horizontal position is
    their integral, computed once on a 1 ms grid (trapezoid with the end-point
    correction, O(h^4)) and interpolated by cubic Hermite (error < 1e-9 m).
    """

    _GRID_S = 1e-3

    def __init__(
        self,
        name: str,
        description: str,
        duration_s: float,
        start_xy: tuple[float, float],
        speed: Blend,
        heading: Blend | Integral,
        z: Blend | Integral,
    ) -> None:
        self.name, self.description, self.duration_s = name, description, duration_s
        self._speed, self._heading, self._z = speed, heading, z
        n = int(np.ceil(duration_s / self._GRID_S)) + 2
        self._tg = np.arange(n) * self._GRID_S
        _, vg, ag, _ = self._horizontal(self._tg)
        h = self._GRID_S
        inc = 0.5 * h * (vg[1:] + vg[:-1]) + h * h / 12.0 * (ag[:-1] - ag[1:])
        self._pg = np.vstack([np.zeros((1, 2)), np.cumsum(inc, axis=0)]) + np.asarray(start_xy)
        self._vg = vg

    def _horizontal(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        s, s1, s2, _ = self._speed.eval(t)
        h, h1, h2, _ = self._heading.eval(t)
        c, sn = np.cos(h), np.sin(h)
        v = np.stack([s * c, s * sn], axis=1)
        a = np.stack([s1 * c - s * h1 * sn, s1 * sn + s * h1 * c], axis=1)
        jx = s2 * c - 2 * s1 * h1 * sn - s * h2 * sn - s * h1**2 * c
        jy = s2 * sn + 2 * s1 * h1 * c + s * h2 * c - s * h1**2 * sn
        return np.empty(0), v, a, np.stack([jx, jy], axis=1)

    def _position_xy(self, t: np.ndarray) -> np.ndarray:
        h = self._GRID_S
        k = np.clip((t / h).astype(int), 0, self._tg.size - 2)
        u = ((t - self._tg[k]) / h)[:, None]
        p0, p1 = self._pg[k], self._pg[k + 1]
        m0, m1 = self._vg[k] * h, self._vg[k + 1] * h
        h00 = 2 * u**3 - 3 * u**2 + 1
        h10 = u**3 - 2 * u**2 + u
        h01 = -2 * u**3 + 3 * u**2
        h11 = u**3 - u**2
        return h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1

    def eval_enu(self, t: np.ndarray) -> Kinematics:
        t = np.asarray(t, dtype=float)
        _, v, a, j = self._horizontal(t)
        z, z1, z2, z3 = self._z.eval(t)
        p = np.column_stack([self._position_xy(t), z])
        return (
            p,
            np.column_stack([v, z1]),
            np.column_stack([a, z2]),
            np.column_stack([j, z3]),
        )
