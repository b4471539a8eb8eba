"""References the flight modes fly: hold, point to point, and a mission's waypoints.

All in world NED. A point-to-point move is a quintic (minimum-jerk shaped)
blend per axis from rest to rest.

A mission becomes one reference made of per-leg profiles: every waypoint is a
knot with a position, a velocity and an acceleration, and each leg is, per
axis, the quintic with those values at both ends, so position, velocity and
acceleration are continuous everywhere (no acceleration step, so no jerk
spike in the supervisor's index at a junction). The knots are chosen so that
the reference never overshoots and never backs away:

- *Estimates*: velocity and acceleration at each waypoint are read off the
  quintic spline through the waypoints between two stops, timed by leg length
  over the speed in force (so a dense mission made from a smooth reference
  is flown as that reference, and a straight line at one speed exactly:
  cruise velocity, no acceleration, no slowing at its waypoints). The
  acceleration is kept within -1/2..2 x the three-point estimate (the change
  of the legs' cruise velocities), so a sharp feature does not make the
  spline bend the straight legs near it; an axis a leg does not move in
  (less than ``_STILL`` of its direction) has velocity and acceleration zero
  at both its ends, so a right-angle corner along the axes stops and a
  straight leg stays straight. Where the spline rings so much that it runs
  backwards along both legs of a point (a short fast leg before a long slow
  one), the point takes the mean of the two legs' cruise velocities instead.
  At a stop (the start, a hold, the end): rest.
- *Speed changes*: each leg is flown at its set speed (the DO_CHANGE_SPEED
  speed in force for it), and a change of speed at a waypoint is flown inside
  the faster of its two legs: that leg slows down to (or speeds up from) the
  speed the waypoint is passed at, which is at most the faster set speed and
  at most ``1 + ENTRY_EXCESS`` (1.25) x the slower, and for a slower leg flown
  in more than ``SAMPLE_S`` (1 s) proportionally closer to its speed (a 20 s
  inspection pass: within 1.25 %). The margin is for a smooth speed profile
  written as short legs, each at its mean speed (the dense T2/T4/BRAKE
  missions, 0.5 s a leg, change speed by up to 50 % from one leg to the next,
  and their reference passes each waypoint near the mean of the two). So no
  leg is flown faster than the larger of its set speed and the speeds its
  waypoints may be passed at; a leg that would be (by more than 1.5 %,
  ``SPEED_TOL``) is corrected (*Checks*).
- *Speed caps*: the speed at each waypoint is lowered (forward, then
  backward) until every leg can change speed within its length at 0.8 x the
  acceleration limit; the acceleration is capped there too.
- *Leg time*: length over the speed in force where both ends were estimated
  near that speed (scaled as their speeds were lowered); else the time of a
  smooth change between its end speeds. Either way no longer than a
  rest-to-rest quintic peaking at the speed (or at what the limit allows on
  that leg): ends lowered towards rest (to keep a leg in its box) must not
  stretch the leg's time, or the overshoot (end speed x time) never shrinks.
- *Checks*: every leg is sampled; an axis that leaves the leg's bounding
  box by more than ``BOX_TOL_M`` has its end values shrunk, a leg over its
  speed (above) has its ends' accelerations shrunk and, where its mean speed
  is above its ends' (a hump), a lower mean (not while it is out of its
  box: a longer leg would swing wider), a leg over the acceleration or the
  jerk limit is slowed (its time and the speed at its ends), until none is
  (the jerk limit keeps the supervisor's jerk term, which is computed from
  this reference, from spiking where a leg changes speed); the plan says
  which legs were slowed and by how much (:meth:`MissionPlan.slowed`; a leg
  given a lower mean for its speed is not counted as slowed). If that does
  not settle in ``_ATTEMPTS`` rounds, the vehicle stops at every waypoint:
  rest-to-rest quintics, each monotone in every axis and within the limit,
  the plan that always exists.

What cannot be planned (a non-finite point, a leg longer than ``MAX_LEG_M``,
a leg whose limits cannot be met) raises :class:`PlanError` with the reason:
the planner never returns a reference it cannot keep.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline

from autopilot.control.types import Reference, reference_of
from mavcontract.trajectory.profiles import smoothstep

__all__ = [
    "BOX_TOL_M",
    "ENTRY_EXCESS",
    "MAX_LEG_M",
    "Hold",
    "MissionPlan",
    "PlanError",
    "PointToPoint",
    "Slowed",
    "plan_mission",
]

#: how far [m] a leg's reference may leave the bounding box of its two waypoints
BOX_TOL_M = 0.25
#: the longest leg [m] the planner takes (the local NED frame is flat: beyond
#: this the reference is no longer the geodetic leg a ground station drew)
MAX_LEG_M = 200_000.0
#: the slowest a leg may be flown [m/s] (below it the leg is refused: it cannot be planned)
MIN_SPEED_M_S = 0.05
#: how much faster [fraction] than its set speed the slower of two legs may be entered
#: or left if it is flown in at most ``SAMPLE_S`` (a longer one: this x ``SAMPLE_S`` over
#: its time); see the module's *Speed changes*
ENTRY_EXCESS = 0.25
#: [s] a leg flown in this or less may be a sample of a smooth speed profile (the dense
#: missions' legs are 0.5 s), where a waypoint is passed near the mean of its legs' speeds
SAMPLE_S = 1.0
#: how much faster than it may be (its set speed, or its ends' entry caps) a leg's
#: reference may be before the planner lengthens the leg
SPEED_TOL = 1.015
_RAMP = 1.875  # a rest-to-rest quintic peaks at 1.875 x its mean speed
_GRID = np.linspace(0.0, 1.0, 41)
_ATTEMPTS = 80  # rounds of shrinking and slowing before the planner stops at every point
_STILL = 1e-4  # a leg whose direction has less than this in an axis does not move in it


class PlanError(ValueError):
    """A mission the planner cannot turn into a reference; the message says which leg, why."""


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
        self.duration_s = max(min_s, _RAMP * distance / max(speed_m_s, 0.1))
        self._delta = self.p1 - self.p0

    def at(self, t: float) -> Reference:
        """Each axis is a :class:`~mavcontract.trajectory.profiles.Blend` of one step
        over the same time, so one smooth step serves all three (the same operations,
        so the same bits, as evaluating the three Blends; a landing's every step)."""
        tau = self.duration_s
        tt = np.array([min(max(t, 0.0), tau + 1.0)])
        s, s1, s2, s3 = (float(k[0]) for k in smoothstep(tt / tau))
        d = self._delta
        return Reference.of(self.p0 + d * s, 0.0 + d * s1 / tau, 0.0 + d * s2 / tau**2,
                            0.0 + d * s3 / tau**3)  # fmt: skip


@dataclass(frozen=True)
class Slowed:
    """A run of consecutive legs the planner slowed: legs ``first``..``last`` (leg i
    ends at point i + 1), by up to ``factor`` (duration), as they asked up to
    ``asked_m_s2`` and ``asked_m_s3`` (peak acceleration and jerk, unslowed)."""

    first: int
    last: int
    factor: float
    asked_m_s2: float
    asked_m_s3: float


def _quintic(
    p0: np.ndarray, v0: np.ndarray, a0: np.ndarray,
    p1: np.ndarray, v1: np.ndarray, a1: np.ndarray, T: np.ndarray,
) -> np.ndarray:  # fmt: skip
    """Coefficients ``c[k, i, axis]`` of x(t) = sum_i c_i t^i on [0, T_k] per leg k, from
    the position, velocity and acceleration at both ends (all (n, 3); T (n,))."""
    T1 = T[:, None]
    d = p1 - p0 - v0 * T1 - 0.5 * a0 * T1**2
    dv = (v1 - v0 - a0 * T1) * T1
    da = (a1 - a0) * T1**2
    c = np.empty((len(T), 6, 3))
    c[:, 0], c[:, 1], c[:, 2] = p0, v0, 0.5 * a0
    c[:, 3] = (10.0 * d - 4.0 * dv + 0.5 * da) / T1**3
    c[:, 4] = (-15.0 * d + 7.0 * dv - da) / T1**4
    c[:, 5] = (6.0 * d - 3.0 * dv + 0.5 * da) / T1**5
    return c


def _eval(c: np.ndarray, t: np.ndarray, order: int) -> np.ndarray:
    """The ``order``-th derivative of the legs ``c`` (n, 6, 3) at times ``t`` (n, m)."""
    out = np.zeros((*t.shape, 3))
    for i in range(5, order - 1, -1):  # Horner, on the differentiated polynomial
        k = math.factorial(i) // math.factorial(i - order)
        out = out * t[..., None] + k * c[:, None, i, :]
    return out


@dataclass
class MissionPlan:
    """A smooth reference through waypoints, with the time each is reached.

    ``knots`` are the times [s] of the kept points and of the ends of their
    holds; between two knots the reference is one quintic per axis
    (``coeffs``). ``times[i]`` is when given point i is reached (the start of
    its hold; a repeated point shares the time of the one it repeats),
    ``leg_factors[k]`` how much leg k was stretched, ``asked_m_s2[k]`` and
    ``asked_m_s3[k]`` the peak acceleration and jerk it asked before.
    """

    times: np.ndarray  # (n,) [s] from the plan's start, one per point given
    knots: np.ndarray  # (s + 1,) [s] segment boundaries
    coeffs: np.ndarray  # (s, 6, 3) per-segment polynomial in time since its start
    duration_s: float
    kept: np.ndarray  # (m,) indices of the points given that the plan flies (no repeats)
    leg_factors: np.ndarray  # (m - 1,) 1.0 = as asked; leg k ends at point kept[k + 1]
    asked_m_s2: np.ndarray  # (m - 1,) peak acceleration each leg asked, unslowed
    asked_m_s3: np.ndarray  # (m - 1,) and peak jerk

    def __post_init__(self) -> None:
        self._knot_list = [float(k) for k in self.knots]  # for at(): bisect, no numpy
        self._rows = _reference_rows(self.coeffs)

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
                               float(self.asked_m_s2[sl].max()),
                               float(self.asked_m_s3[sl].max())))  # fmt: skip
            i = j + 1
        return runs

    def _segment(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        k = np.clip(np.searchsorted(self.knots, t, side="right") - 1, 0, len(self.coeffs) - 1)
        return k, np.clip(t - self.knots[k], 0.0, self.knots[k + 1] - self.knots[k])

    def at(self, t: float) -> Reference:
        """The reference at ``t`` [s]: one product of the powers of the time into the
        segment with the segment's rows (every control step of a mission)."""
        # the segment of one time as _segment finds it, in plain floats
        knots = self._knot_list
        k = min(max(bisect.bisect_right(knots, t) - 1, 0), len(self.coeffs) - 1)
        tt = min(max(t - knots[k], 0.0), knots[k + 1] - knots[k])
        t2 = tt * tt
        return reference_of(np.array((1.0, tt, t2, t2 * tt, t2 * t2, t2 * t2 * tt)) @ self._rows[k])

    def sample(self, t: np.ndarray, order: int = 0) -> np.ndarray:
        """The ``order``-th derivative of the reference (n, 3) at times ``t`` (n,) [s]."""
        k, tt = self._segment(np.asarray(t, dtype=float))
        return _eval(self.coeffs[k], tt[:, None], order)[:, 0]


def _reference_rows(coeffs: np.ndarray) -> np.ndarray:
    """Per segment, the (6, 14) matrix that takes the powers (1, t, ..., t^5) of the time
    into the segment to its Reference vector: position, velocity, acceleration, jerk
    (the derivatives' coefficients, shifted down by their powers), yaw and its rate 0."""
    n = len(coeffs)
    rows = np.zeros((n, 6, 14))
    for order in range(4):
        for i in range(order, 6):  # c_i t^i contributes i!/(i-order)! c_i t^(i-order)
            scale = math.factorial(i) // math.factorial(i - order)
            rows[:, i - order, 3 * order : 3 * order + 3] = scale * coeffs[:, i, :]
    return rows


@dataclass
class _Legs:
    """The mission's kept points and what the planner knows of each leg."""

    pts: np.ndarray  # (m, 3) [m]
    length: np.ndarray  # (m - 1,) [m]
    unit: np.ndarray  # (m - 1, 3) direction
    speed: np.ndarray  # (m - 1,) [m/s] asked
    stop: np.ndarray  # (m,) bool: at rest at this point (start, holds, end)


def _local_derivs(pts: np.ndarray, tn: np.ndarray, stop: np.ndarray) -> tuple[np.ndarray, ...]:
    """Velocity and acceleration (m, 3) at every point, read off the quintic spline
    through the points between two stops at the times ``tn`` [s] (third and fourth
    derivatives zero at its ends, so a straight line flown at one speed is
    reproduced exactly, and a dense smooth mission closely). Stops get zeros."""
    m = len(pts)
    v, a = np.zeros((m, 3)), np.zeros((m, 3))
    zero = [(3, np.zeros(3)), (4, np.zeros(3))]
    cuts = np.flatnonzero(stop)
    for i0, i1 in zip(cuts[:-1], cuts[1:], strict=True):
        if i1 - i0 < 2:
            continue
        sl = slice(i0, i1 + 1)
        spline = make_interp_spline(tn[sl], pts[sl], k=5, bc_type=(zero, zero))
        v[i0 + 1 : i1] = spline(tn[i0 + 1 : i1], 1)
        a[i0 + 1 : i1] = spline(tn[i0 + 1 : i1], 2)
    return v, a


def _limit_accel(a: np.ndarray, legs: _Legs) -> np.ndarray:
    """Keep the spline's knot accelerations near the three-point estimate (the change
    of the legs' cruise velocities over their mean time): per axis between -1/2 and
    2 x it, so the spline's ringing next to a sharp feature does not bend the
    straight legs around it (on a line flown at one speed the estimate is 0)."""
    cruise = legs.speed[:, None] * legs.unit
    d_in, d_out = cruise[:-1], cruise[1:]
    t = legs.length / legs.speed
    a3 = 2.0 * (d_out - d_in) / (t[:-1] + t[1:])[:, None]
    ai = a[1:-1]
    ai = np.clip(ai, np.minimum(-0.5 * a3, 2.0 * a3), np.maximum(-0.5 * a3, 2.0 * a3))
    a = a.copy()
    a[1:-1] = ai
    a[legs.stop] = 0.0
    return a


def _ramp_length(w0: float, w1: float, accel: float) -> float:
    """Distance [m] a smoothstep change of speed from ``w0`` to ``w1`` [m/s] needs to
    stay within ``accel`` [m/s^2]: peak 1.5 dw / T with T = 2 d / (w0 + w1)."""
    return 0.75 * abs(w1 - w0) * (w0 + w1) / accel


def _entry_caps(legs: _Legs) -> tuple[np.ndarray, np.ndarray]:
    """The fastest [m/s] each point may be passed by the legs' set speeds (0 at a
    stop), and the fastest each leg may be flown: its set speed, or the speed its
    ends may be passed at if that is more (the slower leg of a speed change)."""
    lo = np.minimum(legs.speed[:-1], legs.speed[1:])
    hi = np.maximum(legs.speed[:-1], legs.speed[1:])
    t = legs.length / legs.speed
    t_lo = np.where(legs.speed[:-1] <= legs.speed[1:], t[:-1], t[1:])  # the slower leg's
    excess = ENTRY_EXCESS * np.minimum(1.0, SAMPLE_S / t_lo)
    at_point = np.zeros(len(legs.pts))
    at_point[1:-1] = np.minimum(hi, (1.0 + excess) * lo)
    at_point[legs.stop] = 0.0
    return at_point, np.maximum.reduce([legs.speed, at_point[:-1], at_point[1:]])


def _speed_caps(length: np.ndarray, speed: np.ndarray, accel: float) -> np.ndarray:
    """The fastest [m/s] each point may be passed, no faster than ``speed`` there, so
    that every leg can change speed within its length (forward, then backward)."""
    caps = speed.astype(float).copy()
    for order in (range(len(length)), range(len(length) - 1, -1, -1)):
        for k in order:
            a, b = (k, k + 1) if order.step == 1 else (k + 1, k)
            if caps[b] > caps[a] and _ramp_length(caps[a], caps[b], accel) > length[k]:
                caps[b] = math.sqrt(caps[a] ** 2 + accel * length[k] / 0.75)
    return caps


def _knot_states(
    legs: _Legs, shrink_v: np.ndarray, shrink_a: np.ndarray, stretch: np.ndarray,
    mean_cap: np.ndarray, v0: np.ndarray, a0: np.ndarray, accel: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """Velocity, acceleration (m, 3) at every point and the time (m - 1,) of every leg.

    ``stretch`` (per leg) slows a leg: its time, and the speed at its ends (a point
    is passed as slowly as the slower of its legs asks), ``mean_cap`` [m/s] bounds
    its mean speed only, not its ends (to keep it within its speed); ``accel`` is
    what the speed caps allow."""
    nominal = legs.length / legs.speed
    v, a = _local_derivs(legs.pts, np.concatenate([[0.0], np.cumsum(nominal)]), legs.stop)
    # where the spline rings so much that it runs backwards along both legs of a point
    # (a short fast leg before a long slow one), the mean of the legs' cruise velocities
    cruise = legs.speed[:, None] * legs.unit
    inner = v[1:-1]
    back = (np.einsum("ij,ij->i", inner, legs.unit[:-1]) < 0.0) & (
        np.einsum("ij,ij->i", inner, legs.unit[1:]) < 0.0
    )
    inner[back] = 0.5 * (cruise[:-1] + cruise[1:])[back]  # (a stop's 0 is not backwards)
    # an axis a leg does not move in stays still at both its ends (straight legs stay straight)
    still = np.abs(legs.unit) <= _STILL
    fixed = np.zeros(v.shape, bool)
    fixed[:-1] |= still
    fixed[1:] |= still
    v[fixed], a[fixed] = 0.0, 0.0
    a = _limit_accel(a, legs)
    v[0] = v0
    # a speed change is flown in the faster leg: a point no faster than its entry cap
    entry = _entry_caps(legs)[0]
    g = np.minimum(1.0, entry / np.maximum(np.linalg.norm(v, axis=1), 1e-9))
    v *= g[:, None]
    a *= (g**2)[:, None]
    v[0] = v0
    ends = _along(v, legs.unit)  # as estimated: the speeds the leg times are made for
    norm = np.linalg.norm(v, axis=1)
    caps = _speed_caps(legs.length, norm, accel) if math.isfinite(accel) else norm
    slow = 1.0 / np.maximum(np.concatenate([[1.0], stretch]), np.concatenate([stretch, [1.0]]))
    g = np.minimum(1.0, caps / np.maximum(norm, 1e-9)) * slow
    v *= shrink_v * g[:, None]
    a *= shrink_a * (g**2)[:, None]
    a *= np.minimum(1.0, accel / np.maximum(np.linalg.norm(a, axis=1), 1e-9))[:, None]
    v[0], a[0] = v0, a0
    # leg time: where both ends were estimated near the speed, length over speed, scaled
    # as their speeds were; else the time of a smooth change between the end speeds;
    # either way at most that of a rest-to-rest quintic peaking at the speed (or at
    # what ``accel`` allows on the leg: its peak is 5.77 L / T^2). Without that bound
    # a leg whose ends the box check shrinks towards rest gets slower as they do, so
    # its overshoot (end speed x time) stays and its time grows without end.
    w = _along(v, legs.unit)
    near = np.minimum(ends[0], ends[1]) >= 0.5 * legs.speed
    ratio = (w[0] + w[1]) / np.maximum(ends[0] + ends[1], 1e-9)
    peak = np.minimum(legs.speed, _RAMP * np.sqrt(accel * legs.length / 5.7735)) / stretch
    mean = np.where(near, legs.speed * ratio, 0.5 * (w[0] + w[1]))
    return v, a, legs.length / np.minimum(np.maximum(mean, peak / _RAMP), mean_cap)


def _along(v: np.ndarray, unit: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The speed [m/s] along each leg at its start and at its end (0 if backwards)."""
    start = np.maximum(np.einsum("ij,ij->i", v[:-1], unit), 0.0)
    end = np.maximum(np.einsum("ij,ij->i", v[1:], unit), 0.0)
    return start, end


def _outside_box(c: np.ndarray, p0: np.ndarray, p1: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n, 3) how far [m] each leg leaves its bounding box, per axis."""
    x = _eval(c, _GRID[None, :] * T[:, None], 0)  # (n, g, 3)
    lo, hi = np.minimum(p0, p1)[:, None, :], np.maximum(p0, p1)[:, None, :]
    return np.maximum(lo - x, x - hi).max(axis=1).clip(min=0.0)


def _peak_accel(c: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,) the largest acceleration [m/s^2] of each leg."""
    return np.linalg.norm(_eval(c, _GRID[None, :] * T[:, None], 2), axis=2).max(axis=1)


def _peak_jerk(c: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,) the largest jerk [m/s^3] of each leg."""
    return np.linalg.norm(_eval(c, _GRID[None, :] * T[:, None], 3), axis=2).max(axis=1)


def _peak_speed(c: np.ndarray, T: np.ndarray) -> np.ndarray:
    """(n,) the largest speed [m/s] of each leg."""
    return np.linalg.norm(_eval(c, _GRID[None, :] * T[:, None], 1), axis=2).max(axis=1)


def _fit(
    legs: _Legs, max_accel: float, max_jerk: float, v0: np.ndarray, a0: np.ndarray
) -> tuple[tuple[np.ndarray, np.ndarray], np.ndarray, np.ndarray]:
    """Per-leg quintics within the box, the speeds and the acceleration and jerk limits:
    the coefficients, the leg times, the peak acceleration and jerk each leg asked
    before any slowing, and the mean speed [m/s] each leg was held to, to keep its
    speed (inf: none). If no such plan is found in ``_ATTEMPTS`` rounds, the vehicle
    stops at every point."""
    m = len(legs.pts)
    shrink_v, shrink_a = np.ones((m, 3)), np.ones((m, 3))
    stretch, mean_cap = np.ones(m - 1), np.full(m - 1, np.inf)
    fastest = _entry_caps(legs)[1] * SPEED_TOL
    replan = bool(np.any(v0) or np.any(a0))  # the first leg starts as the vehicle flies
    p0, p1 = legs.pts[:-1], legs.pts[1:]
    plan_accel = 0.8 * max_accel  # what the speed caps plan with: a margin for the corners
    v, a, T = _knot_states(legs, shrink_v, shrink_a, stretch, mean_cap, v0, a0, np.inf)
    c = _quintic(p0, v[:-1], a[:-1], p1, v[1:], a[1:], T)
    asked = np.stack([_peak_accel(c, T), _peak_jerk(c, T)])
    for _ in range(_ATTEMPTS):
        v, a, T = _knot_states(legs, shrink_v, shrink_a, stretch, mean_cap, v0, a0, plan_accel)
        c = _quintic(p0, v[:-1], a[:-1], p1, v[1:], a[1:], T)
        acc = _peak_accel(c, T)
        out = _outside_box(c, p0, p1, T)
        if replan:
            out[0] = 0.0
        jerk = _peak_jerk(c, T)
        speed = _peak_speed(c, T)
        if replan:
            speed[0] = 0.0
        bad, fast, jerky = out > BOX_TOL_M, acc > max_accel, jerk > max_jerk
        # over its speed (a leg out of its box swings wide: its ends are shrunk first, as
        # a longer leg would swing wider)
        hurried = (speed > fastest) & ~bad.any(axis=1)
        if not (bad.any() or fast.any() or jerky.any() or hurried.any()):
            return (c, T), asked, mean_cap
        # a leg over its speed: where its mean is above its ends' (a hump), a lower mean
        # (it takes longer), and less acceleration at its ends (the quintic overshoots
        # their speed with it, the more the longer the leg)
        mean = legs.length / T
        hump = hurried & (mean > 0.5 * np.sum(_along(v, legs.unit), axis=0))
        mean_cap[hump] = mean[hump] * fastest[hump] / speed[hump] * 0.999
        for k in np.flatnonzero(hurried):
            shrink_a[k + 1 if k == 0 and replan else k : k + 2] *= 0.7
        for k, axis in zip(*np.nonzero(bad), strict=True):
            for i in (k, k + 1):  # the ends of leg k, in that axis
                if i == 0 and replan:
                    continue
                if shrink_a[i, axis] > 0.05:
                    shrink_a[i, axis] *= 0.5
                else:
                    shrink_a[i, axis] = 0.0
                    shrink_v[i, axis] *= 0.7
        # fly those legs slower: acceleration goes with 1 / time^2, jerk with 1 / time^3
        grow = np.maximum(np.sqrt(acc / max_accel), np.cbrt(jerk / max_jerk))
        stretch[fast | jerky] *= grow[fast | jerky] * 1.02
    return _stop_at_every_point(legs, max_accel, max_jerk, v0, a0), asked, mean_cap


def _stop_at_every_point(
    legs: _Legs, max_accel: float, max_jerk: float, v0: np.ndarray, a0: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The plan that always exists: at rest at every point, each leg a rest-to-rest
    quintic (monotone in every axis, so in its box) no faster than its speed and
    within the limits (peaks 5.77 L / T^2, 60 L / T^3); a replan's first leg
    starts as it flies."""
    m = len(legs.pts)
    v, a = np.zeros((m, 3)), np.zeros((m, 3))
    v[0], a[0] = v0, a0
    T = np.maximum.reduce([_RAMP * legs.length / legs.speed,
                           np.sqrt(5.7735 * legs.length / (0.98 * max_accel)),
                           np.cbrt(60.0 * legs.length / (0.98 * max_jerk))])  # fmt: skip
    p0, p1 = legs.pts[:-1], legs.pts[1:]
    for _ in range(60):
        c = _quintic(p0, v[:-1], a[:-1], p1, v[1:], a[1:], T)
        acc, jerk = _peak_accel(c, T), _peak_jerk(c, T)
        if acc[0] <= max_accel and jerk[0] <= max_jerk:
            return c, T
        T[0] *= max(math.sqrt(acc[0] / max_accel), math.cbrt(jerk[0] / max_jerk)) * 1.02
    raise PlanError(f"leg 0: cannot be flown within {max_accel:.1f} m/s^2 from the current motion")


def plan_mission(
    points: list[np.ndarray],
    speeds: list[float],
    max_accel_m_s2: float,
    holds_s: list[float] | None = None,
    start_velocity: np.ndarray | None = None,
    start_accel: np.ndarray | None = None,
    max_jerk_m_s3: float = math.inf,
) -> MissionPlan:
    """Waypoints (NED) from the current position on; ``speeds[i]`` [m/s] for leg
    i -> i+1; ``holds_s[i]`` [s] to stop at point i (0: fly through; at the start
    only from rest, at the end the plan lasts that much longer). The plan
    starts with ``start_velocity`` / ``start_accel`` (default at rest) and ends at
    rest; legs that ask more than ``max_accel_m_s2`` or ``max_jerk_m_s3`` are
    slowed, each by its own factor (see :meth:`MissionPlan.slowed`).

    Raises :class:`PlanError` (with the leg and the reason) for what cannot be planned.
    """
    pts = np.array(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
        raise PlanError("a waypoint is not a finite NED point")
    n_given = len(pts)
    holds = np.array(holds_s if holds_s is not None else [0.0] * len(pts), dtype=float)
    speeds_arr = np.array(speeds, dtype=float)
    if len(holds) != n_given or len(speeds_arr) != n_given - 1:
        raise PlanError("one speed per leg and one hold per point are needed")
    if not (np.isfinite(holds).all() and (holds >= 0.0).all()):
        raise PlanError("a hold time is not a finite number of seconds")
    if not (np.isfinite(speeds_arr).all() and (speeds_arr >= MIN_SPEED_M_S).all()):
        raise PlanError(f"a leg speed is not finite or under {MIN_SPEED_M_S} m/s")
    if not (math.isfinite(max_accel_m_s2) and max_accel_m_s2 > 0.0):
        raise PlanError("the acceleration limit must be finite and positive")
    lengths = np.linalg.norm(np.diff(pts, axis=0), axis=1)
    keep = np.concatenate([[True], lengths > 1e-3])  # drop repeated points (their holds add up)
    kept = np.flatnonzero(keep)
    for i in np.flatnonzero(~keep):
        holds[np.flatnonzero(keep[: i + 1])[-1]] += holds[i]
    pts, holds = pts[keep], holds[keep]
    if len(pts) < 2:
        raise PlanError("a mission needs two distinct points")
    speed = speeds_arr[keep[1:]]
    diff = np.diff(pts, axis=0)
    length = np.linalg.norm(diff, axis=1)
    if length.max() > MAX_LEG_M:
        k = int(np.argmax(length))
        raise PlanError(f"leg {k}: {length[k]:.0f} m, longer than {MAX_LEG_M:.0f} m")
    stop = np.zeros(len(pts), bool)
    stop[[0, -1]] = True
    stop[1:-1] = holds[1:-1] > 0.0
    legs = _Legs(pts, length, diff / length[:, None], speed, stop)
    v0 = np.zeros(3) if start_velocity is None else np.asarray(start_velocity, float)
    a0 = np.zeros(3) if start_accel is None else np.asarray(start_accel, float)
    if not (np.isfinite(v0).all() and np.isfinite(a0).all()):
        raise PlanError("the start velocity or acceleration is not finite")
    (coeffs, T), asked, mean_cap = _fit(legs, max_accel_m_s2, max_jerk_m_s3, v0, a0)
    ones = np.ones((len(pts), 3))
    _, _, T_asked = _knot_states(legs, ones, ones, np.ones(len(T)), mean_cap, v0, a0, np.inf)
    # insert the holds as constant segments
    seg_c, seg_t = [], [0.0]
    times = np.zeros(len(pts))
    at_rest = not (np.any(v0) or np.any(a0))  # a hold at the start only from rest
    for k in range(len(T)):
        times[k] = seg_t[-1]  # point k reached: its hold begins
        if holds[k] > 0.0 and (k > 0 or at_rest):
            hold = np.zeros((6, 3))
            hold[0] = pts[k]
            seg_c.append(hold)
            seg_t.append(seg_t[-1] + float(holds[k]))
        seg_c.append(coeffs[k])
        seg_t.append(seg_t[-1] + float(T[k]))
    times[-1] = seg_t[-1]
    if holds[-1] > 0.0:  # the last point's hold (a NAV_DELAY there, a waypoint's hold time)
        hold = np.zeros((6, 3))
        hold[0] = pts[-1]
        seg_c.append(hold)
        seg_t.append(seg_t[-1] + float(holds[-1]))
    total = seg_t[-1]
    if not math.isfinite(total):
        raise PlanError("the plan's duration is not finite")
    owner = np.cumsum(keep) - 1  # given point -> the kept point it is (or repeats)
    factors = T / T_asked
    return MissionPlan(times[owner[:n_given]], np.array(seg_t), np.array(seg_c), total,
                       kept, factors, asked[0], asked[1])  # fmt: skip
