"""What a needed switch, a false switch and a response delay are.

The paper counts "false switches" and a "response delay" (Table 6, Sec. 4.3)
without defining either. Ours, from its own critical state (Eq. 33: attitude
over 30 deg or body rate over 2 rad/s):

- **critical interval**: where the *reference* demands the critical state,
  i.e. the thrust direction it needs, b3_d ~ g e3 - a_d (NED), is tilted over
  ``CRITICAL_TILT_RAD`` from vertical, or the attitude rate it needs,
  sqrt(|d b3_d/dt|^2 + yaw_dot^2), exceeds ``CRITICAL_RATE_RAD_S``. It is a
  property of the path alone, the same for every law and seed, so it marks
  where a switch is needed without asking a law what it did.
- **justified switch**: a switch to the geometric law at t_s inside a critical
  interval widened at its start by ``LEAD_TOLERANCE_S`` (a proactive switch
  shortly before the need is the point of the method, not a fault);
- **false switch**: every other switch to the geometric law; the **false
  switch rate** is their number per minute of flight; the **false switch
  percentage** is their share of all switches to the geometric law;
- **response delay** of a critical interval: t of the first switch to the
  geometric law at or after (start - ``LEAD_TOLERANCE_S``) minus the start of the
  interval (negative: the switch came ahead of the need); an interval with
  no such switch before its end is **missed** (no delay, counted apart);
- **warning lead time**: from the first "P above P_th" warning at or after
  (start - ``LEAD_TOLERANCE_S`` - ``WARNING_WINDOW_S``) to the switch that
  answered the interval, and to the interval's start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from autopilot.supervisor import P_WARNING
from mavcontract.trajectory import Trajectory

__all__ = [
    "CRITICAL_RATE_RAD_S",
    "CRITICAL_TILT_RAD",
    "LEAD_TOLERANCE_S",
    "WARNING_WINDOW_S",
    "Judgement",
    "critical_intervals",
    "judge",
]

CRITICAL_TILT_RAD = math.radians(30.0)  # Eq. 33
CRITICAL_RATE_RAD_S = 2.0  # Eq. 33
LEAD_TOLERANCE_S = 1.0  # ours: the paper claims warnings 0.2-1.2 s ahead
WARNING_WINDOW_S = 2.0  # ours: how far before the lead tolerance a warning may lie


def demanded_attitude(
    traj: Trajectory, ts_s: float, gravity_m_s2: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times [s], demanded tilt [rad] and demanded attitude rate [rad/s] on a Ts grid."""
    t = np.arange(int(round(traj.duration_s / ts_s)) + 1) * ts_s
    # one call for the whole grid: its rows equal ``traj.sample(t_k)`` bit for bit
    # (tests/test_trajectories.py), at a fraction of the cost of a call per sample
    refs = traj.grid(t)
    acc = refs.x_ddot
    yaw_rate = refs.vectors[:, 13]
    thrust = np.column_stack([-acc[:, 0], -acc[:, 1], gravity_m_s2 - acc[:, 2]])
    b3 = thrust / np.linalg.norm(thrust, axis=1, keepdims=True)
    tilt = np.arccos(np.clip(b3[:, 2], -1.0, 1.0))
    b3_rate = np.linalg.norm(np.gradient(b3, ts_s, axis=0), axis=1)
    return t, tilt, np.hypot(b3_rate, yaw_rate)


def critical_intervals(
    traj: Trajectory, ts_s: float, gravity_m_s2: float
) -> list[tuple[float, float]]:
    """Closed intervals [s] where the reference demands the critical state."""
    t, tilt, rate = demanded_attitude(traj, ts_s, gravity_m_s2)
    critical = (tilt > CRITICAL_TILT_RAD) | (rate > CRITICAL_RATE_RAD_S)
    out: list[tuple[float, float]] = []
    start = None
    for tk, c in zip(t, critical, strict=True):
        if c and start is None:
            start = float(tk)
        elif not c and start is not None:
            out.append((start, float(tk)))
            start = None
    if start is not None:
        out.append((start, float(t[-1])))
    return out


@dataclass(frozen=True)
class Judgement:
    """One flight's switches judged against its critical intervals."""

    switches: int  # to the geometric law
    false_switches: int
    missed: int  # critical intervals no switch answered
    delays_s: tuple[float, ...]  # one per answered interval
    lead_to_switch_s: tuple[float, ...]  # P warning -> answering switch
    lead_to_critical_s: tuple[float, ...]  # P warning -> interval start

    @property
    def false_percent(self) -> float:
        return 100.0 * self.false_switches / self.switches if self.switches else 0.0


def judge(
    events: Sequence[tuple[float, str, str]], intervals: Sequence[tuple[float, float]]
) -> Judgement:
    """Judge ``events`` as (t [s], kind, reason) against critical ``intervals``."""
    ups = sorted(t for t, kind, _ in events if kind == "switch")
    p_warnings = sorted(t for t, kind, why in events if kind == "warning" and why == P_WARNING)
    justified = {t for t in ups if any(a - LEAD_TOLERANCE_S <= t <= b for a, b in intervals)}
    delays, to_switch, to_critical = [], [], []
    missed = 0
    for a, b in intervals:
        answer = next((t for t in ups if a - LEAD_TOLERANCE_S <= t <= b), None)
        if answer is None:
            missed += 1
            continue
        delays.append(answer - a)
        early = a - LEAD_TOLERANCE_S - WARNING_WINDOW_S
        warning = next((t for t in p_warnings if early <= t <= answer), None)
        if warning is not None:
            to_switch.append(answer - warning)
            to_critical.append(a - warning)
    return Judgement(
        len(ups),
        len(ups) - len(justified),
        missed,
        tuple(delays),
        tuple(to_switch),
        tuple(to_critical),
    )
