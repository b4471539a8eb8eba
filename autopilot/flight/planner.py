"""References the flight modes fly: hold, point to point, and a mission's waypoints.

All in world NED. A point-to-point move is a quintic (minimum-jerk shaped)
blend per axis from rest to rest. A mission's waypoints become one smooth,
time-parametrised reference: each leg takes its length over the speed in
force (DO_CHANGE_SPEED, else the default), and a quintic spline through the
waypoints at those times (at rest at both ends, and at every waypoint with a
hold time) gives continuous position, velocity, acceleration and jerk. Where a
leg asks for more than the vehicle can do (``max_accel`` along the path) that
leg, and only it, is stretched in time until it is within the limit; the
plan says which legs were slowed and by how much (:meth:`MissionPlan.slowed`).
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline

from autopilot.control.types import Reference
from mavcontract.trajectory.profiles import Blend, Step

__all__ = ["Hold", "MissionPlan", "PointToPoint", "Slowed", "plan_mission"]


class Hold:
    """Stay at ``x`` [m, NED]."""

    def __init__(self, x: np.ndarray) -> None:
        self.ref = Reference.of(np.asarray(x, dtype=float))
        self.duration_s = 0.0

    def at(self, t: float) -> Reference:
        return self.ref


class PointToPoint:
    """From ``p0`` to ``p1`` [m, NED], rest to rest, in ``duration_s``."""

    def __init__(
        self, p0: np.ndarray, p1: np.ndarray, speed_m_s: float, min_s: float = 1.0
    ) -> None:
        self.p0, self.p1 = np.asarray(p0, float), np.asarray(p1, float)
        distance = float(np.linalg.norm(self.p1 - self.p0))
        # a quintic blend peaks at 1.875 x its mean speed
        self.duration_s = max(min_s, 1.875 * distance / max(speed_m_s, 0.1))
        self._axes = [Blend(float(a), (Step(0.0, self.duration_s, float(b - a)),))
                      for a, b in zip(self.p0, self.p1, strict=True)]  # fmt: skip

    def at(self, t: float) -> Reference:
        tt = np.array([min(max(t, 0.0), self.duration_s + 1.0)])
        parts = [ax.eval(tt) for ax in self._axes]
        x, v, a, j = (np.array([p[i][0] for p in parts]) for i in range(4))
        return Reference.of(x, v, a, j)


@dataclass(frozen=True)
class Slowed:
    """A run of consecutive legs the planner slowed: legs ``first``..``last`` (leg i
    ends at point i + 1), by up to ``factor`` (duration), as they asked ``asked_m_s2``."""

    first: int
    last: int
    factor: float
    asked_m_s2: float


class _Piece:
    """One rest-to-rest (or from-the-current-motion) quintic spline through points."""

    def __init__(self, spline: object, duration_s: float) -> None:
        self.spline, self.duration_s = spline, duration_s

    def at(self, t: float) -> Reference:
        tt = min(max(t, 0.0), self.duration_s)
        s = self.spline
        return Reference.of(s(tt), s(tt, 1), s(tt, 2), s(tt, 3))  # type: ignore[operator]


@dataclass
class MissionPlan:
    """A smooth reference through waypoints, with the time each is reached.

    Pieces are splines between the points where the vehicle must stop (hold
    times), with holds between them; ``times[i]`` is when point i is reached
    (the start of its hold; a repeated point shares the time of the one it
    repeats), ``leg_factors[k]`` how much leg k was stretched.
    """

    times: np.ndarray  # (n,) [s] from the plan's start, one per point given
    pieces: list[tuple[float, _Piece | Hold]]  # (start time [s], piece), in time order
    duration_s: float
    kept: np.ndarray  # (m,) indices of the points given that the plan flies (no repeats)
    leg_factors: np.ndarray  # (m - 1,) 1.0 = as asked; leg k ends at point kept[k + 1]
    asked_m_s2: np.ndarray  # (m - 1,) peak acceleration each leg asked, unslowed

    @property
    def slowed_by(self) -> float:
        """The largest stretch of any leg (1.0: flown as asked)."""
        return float(self.leg_factors.max()) if self.leg_factors.size else 1.0

    def slowed(self, threshold: float = 1.01) -> list[Slowed]:
        """Runs of consecutive legs stretched by more than ``threshold``."""
        runs: list[Slowed] = []
        over = self.leg_factors > threshold
        i = 0
        while i < over.size:
            if not over[i]:
                i += 1
                continue
            j = i
            while j + 1 < over.size and over[j + 1]:
                j += 1
            sl = slice(i, j + 1)
            runs.append(Slowed(i, j, float(self.leg_factors[sl].max()),
                               float(self.asked_m_s2[sl].max())))  # fmt: skip
            i = j + 1
        return runs

    def at(self, t: float) -> Reference:
        starts = [p[0] for p in self.pieces]
        k = max(0, bisect.bisect_right(starts, t) - 1)
        t0, piece = self.pieces[k]
        return piece.at(t - t0)


_REST = np.zeros(3)


def _fit(
    pts: np.ndarray, dt: np.ndarray, max_accel: float, v0: np.ndarray, a0: np.ndarray
) -> tuple[object, np.ndarray, np.ndarray]:
    """Quintic spline through ``pts`` (starting with velocity ``v0``, acceleration
    ``a0``; ending at rest), each leg stretched until its peak acceleration is
    within ``max_accel``. Returns the spline, the leg stretch factors and the
    peak acceleration each leg asked before stretching."""
    factors = np.ones(dt.size)
    asked = np.zeros(dt.size)
    bc = ([(1, v0), (2, a0)], [(1, _REST), (2, _REST)])
    probe = np.linspace(0.0, 1.0, 24)
    spline = None
    for attempt in range(24):
        times = np.concatenate([[0.0], np.cumsum(dt * factors)])
        spline = make_interp_spline(times, pts, k=5, bc_type=bc)
        t_probe = times[:-1, None] + probe[None, :] * np.diff(times)[:, None]
        acc = np.linalg.norm(spline(t_probe.ravel(), 2), axis=1).reshape(t_probe.shape)
        peaks = acc.max(axis=1)
        if attempt == 0:
            asked = peaks.copy()
        over = peaks > max_accel
        if not over.any() or not np.isfinite(peaks).all():
            break
        if attempt < 16:  # stretch only the legs that ask too much
            factors[over] *= np.sqrt(peaks[over] / max_accel) * 1.02
        else:  # neighbours keep pushing each other over: stretch all alike
            factors *= math.sqrt(float(peaks.max()) / max_accel) * 1.02
    return spline, factors, asked


def plan_mission(
    points: list[np.ndarray],
    speeds: list[float],
    max_accel_m_s2: float,
    holds_s: list[float] | None = None,
    start_velocity: np.ndarray | None = None,
    start_accel: np.ndarray | None = None,
) -> MissionPlan:
    """Waypoints (NED) from the current position on; ``speeds[i]`` [m/s] for leg
    i -> i+1; ``holds_s[i]`` [s] to stop at point i (0: fly through). The plan
    starts with ``start_velocity`` / ``start_accel`` (default at rest) and ends at
    rest; legs that ask more than ``max_accel_m_s2`` are slowed, each by its own
    factor (see :meth:`MissionPlan.slowed`)."""
    pts = np.array(points, dtype=float)
    n_given = len(pts)
    holds = np.array(holds_s if holds_s is not None else [0.0] * len(pts), dtype=float)
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], legs > 1e-3])  # drop repeated points (their holds add up)
    kept = np.flatnonzero(keep)
    for i in np.flatnonzero(~keep):
        holds[np.flatnonzero(keep[: i + 1])[-1]] += holds[i]
    pts, holds = pts[keep], holds[keep]
    speeds_kept = np.array([s for s, k in zip(speeds, keep[1:], strict=True) if k], dtype=float)
    if len(pts) < 2:
        raise ValueError("a mission needs two distinct points")
    legs = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    dt = np.maximum(legs / np.maximum(speeds_kept, 0.1), 0.2)
    stops = [0, *[i for i in range(1, len(pts) - 1) if holds[i] > 0.0], len(pts) - 1]
    v0 = _REST if start_velocity is None else np.asarray(start_velocity, float)
    a0 = _REST if start_accel is None else np.asarray(start_accel, float)
    pieces: list[tuple[float, _Piece | Hold]] = []
    times = np.zeros(len(pts))
    factors = np.ones(len(pts) - 1)
    asked = np.zeros(len(pts) - 1)
    t = 0.0
    for n, (i0, i1) in enumerate(zip(stops[:-1], stops[1:], strict=True)):
        seg_dt = dt[i0:i1].copy()
        if n > 0 or not np.any(v0):  # from rest: a rest-to-rest blend needs 1.875x
            seg_dt[0] *= 1.875
        seg_dt[-1] *= 1.875
        spline, f, a = _fit(pts[i0 : i1 + 1], seg_dt, max_accel_m_s2, v0, a0)
        v0 = a0 = _REST
        factors[i0:i1], asked[i0:i1] = f, a
        seg_times = np.concatenate([[0.0], np.cumsum(seg_dt * f)])
        pieces.append((t, _Piece(spline, float(seg_times[-1]))))
        times[i0 + 1 : i1 + 1] = t + seg_times[1:]  # times[i0]: when its hold began
        t += float(seg_times[-1])
        if holds[i1] > 0.0 and i1 < len(pts) - 1:
            pieces.append((t, Hold(pts[i1])))
            t += float(holds[i1])
    owner = np.cumsum(keep) - 1  # given point -> the kept point it is (or repeats)
    return MissionPlan(times[owner[:n_given]], pieces, t, kept, factors, asked)
