"""The proactive index P of a setpoint stream (OFFBOARD): paper Eq. 35-38 on the
setpoints' own history instead of on a reference sampled every step.

A mission's P differentiates the reference position three times on the
control grid (``autopilot.supervisor``): that reference is smooth. Streamed
setpoints are not: they arrive every 50 ms or so (MAVSDK sends at 20 Hz),
irregularly in autopilot time, and the reference built from them is held
between arrivals, so differences on the control grid would see a step per
arrival. The estimator here differentiates on the *setpoint grid* instead.
For setpoint k, arrived at autopilot time t_k [s], with dt_k = t_k - t_(k-1)::

    v_k = the setpoint's velocity [m/s] if it carries one (all three axes),
          else (x_k - x_(k-1)) / dt_k from its positions [m]
    a_k = the setpoint's acceleration [m/s^2] if it carries one,
          else (v_k - v_(k-1)) / dt_k
    j_k = (a_k - a_(k-1)) / dt_k                                     [m/s^3]

    kappa_bar = |v_k x a_k| / (max(|v_k|, v_min) g)                   [-]  (Eq. 35-36)

Each control step (Ts) then pushes the latest (|j_k| / j_lim)^2 into the
window of the last N_w steps, so j_bar is, as in Eq. 37, the mean over the
last N_w Ts (0.2 s) with the jerk held between setpoints; P = 0.7 kappa_bar
+ 0.3 j_bar (Eq. 38, weights, v_min, j_lim, N_w from ``SupervisorParams``).
Quantities are 0 until their differences exist (the first setpoints), as P
is at a flight's start.

Three guards keep the estimate about the path and not about the link: a
setpoint repeating the previous one exactly (a client re-sending the same
target: MAVSDK re-sends at 20 Hz what it was last given) adds nothing; one
arriving within half a control step of the previous one replaces it
without a difference (dt near 0); and a path whose setpoints have not
changed for two of its intervals (at most ``STATIC_AFTER_S``) has stopped
changing: what was derived is set to rest (a position-only target: v = a =
0; a velocity: a = 0), jerk 0, kappa_bar from what the setpoint gives, so a
step of the target is not held as a jerk for as long as it is re-sent. A stream that
carries velocity and acceleration (MAVSDK ``set_position_velocity_acceleration_ned``)
gives exact curvature and a first-difference jerk; a position-only stream
gives third differences, which amplify the arrival-time jitter (at a high
``--speed`` the client's wall-clock pacing becomes jitter in autopilot time).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from mavcontract.presets import SupervisorParams

__all__ = ["RATIO_CAP", "STATIC_AFTER_S", "PathSample", "SetpointIndex"]


class PathSample(NamedTuple):
    """What a setpoint tells of the path at its arrival time ``t`` [s]: NED position
    [m], velocity [m/s], acceleration [m/s^2]; None where neither given nor derivable."""

    t: float
    x: np.ndarray | None
    v: np.ndarray | None
    a: np.ndarray | None


#: the largest kappa_bar or (|j| / j_lim)^2 taken [-]: a stream whose differences
#: overflow (float32 extremes) counts as this violent, not as calm
RATIO_CAP = 1e6
#: the longest a path may go unchanged [s] before its derived motion is set to rest
STATIC_AFTER_S = 0.5


def _capped(ratio: float) -> float:
    return ratio if ratio <= RATIO_CAP else RATIO_CAP  # NaN (inf - inf) too


def _whole(vec: np.ndarray) -> np.ndarray | None:
    """``vec`` if all three axes are given (finite), else None."""
    return vec if np.isfinite(vec).all() else None


class SetpointIndex:
    """P of a setpoint stream (see the module docstring for the estimator).

    Parameters
    ----------
    prm : SupervisorParams
        Weights, j_lim [m/s^3], v_min [m/s], N_w.
    ts_s : float
        Control step [s] (one window slot per step).
    gravity_m_s2 : float
    """

    def __init__(self, prm: SupervisorParams, ts_s: float, gravity_m_s2: float) -> None:
        self.prm, self.ts_s, self.g = prm, ts_s, gravity_m_s2
        self._window = np.zeros(prm.window_n)
        self.reset()

    def reset(self) -> None:
        """Forget the stream (a new one starts)."""
        self._window[:] = 0.0
        self._slot = 0
        self._last: PathSample | None = None
        self._before: PathSample | None = None  # the sample before the last
        self._key: bytes | None = None
        self.kappa_bar = 0.0  # [-] of the latest setpoint
        self.jerk_ratio2 = 0.0  # (|j| / j_lim)^2 of the latest setpoint [-]
        self.p = 0.0
        self._interval = STATIC_AFTER_S  # between the last two distinct setpoints [s]
        self._given = (False, False)  # the latest gave its velocity, its acceleration
        self._static = False  # the path has stopped changing (derived motion at rest)

    def add(self, t: float, x: np.ndarray, v: np.ndarray, a: np.ndarray, key: bytes) -> None:
        """A setpoint arrived at autopilot time ``t`` [s]: position ``x``, velocity ``v``,
        acceleration ``a`` (NED, NaN = not given); ``key`` identifies its content."""
        if key == self._key:
            return  # the same target again: nothing new about the path
        self._key = key
        last = self._last
        replace = last is not None and t - last.t < 0.5 * self.ts_s
        if replace:  # within one step of the last: it replaces that one
            last = self._before
        x_k, v_k, a_k = _whole(x), _whole(v), _whole(a)
        j_k = None
        self._given, self._static = (v_k is not None, a_k is not None), False
        if last is not None and t > last.t:
            dt = self._interval = t - last.t
            if v_k is None and x_k is not None and last.x is not None:
                v_k = (x_k - last.x) / dt
            if a_k is None and v_k is not None and last.v is not None:
                a_k = (v_k - last.v) / dt
            if a_k is not None and last.a is not None:
                j_k = (a_k - last.a) / dt
        if not replace:
            self._before = self._last
        self._last = PathSample(t, x_k, v_k, a_k)
        if v_k is not None and a_k is not None:
            self.kappa_bar = self._kappa(v_k, a_k)
        if j_k is not None:
            with np.errstate(over="ignore", invalid="ignore"):  # float32 extremes: capped
                self.jerk_ratio2 = _capped(float(j_k @ j_k) / self.prm.jerk_limit_m_s3**2)

    def _kappa(self, v: np.ndarray, a: np.ndarray) -> float:
        """kappa_bar [-] of velocity ``v`` [m/s] and acceleration ``a`` [m/s^2]."""
        with np.errstate(over="ignore", invalid="ignore"):
            speed = max(float(np.linalg.norm(v)), self.prm.min_speed_m_s)
            return _capped(float(np.linalg.norm(np.cross(v, a))) / (speed * self.g))

    def _settle(self) -> None:
        """The path has stopped changing: its derived motion at rest (module docstring)."""
        last = self._last
        assert last is not None
        v_given, a_given = self._given
        v = last.v if v_given else (np.zeros(3) if last.x is not None else None)
        a = last.a if a_given else (np.zeros(3) if v is not None else None)
        self._last, self._before, self._static = PathSample(last.t, last.x, v, a), None, True
        self.jerk_ratio2 = 0.0
        self.kappa_bar = self._kappa(v, a) if v is not None and a is not None else 0.0

    def step(self, t: float) -> float:
        """One control step at autopilot time ``t`` [s]: the latest jerk into the window;
        P of this step [-]."""
        last = self._last
        static_after = min(max(2.0 * self._interval, 2.0 * self.ts_s), STATIC_AFTER_S)
        if last is not None and not self._static and t - last.t > static_after:
            self._settle()
        self._window[self._slot] = self.jerk_ratio2
        self._slot = (self._slot + 1) % self._window.size
        j_bar = float(self._window.mean())
        self.p = self.prm.weight_curvature * self.kappa_bar + self.prm.weight_jerk * j_bar
        return self.p
