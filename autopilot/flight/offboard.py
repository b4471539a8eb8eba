"""OFFBOARD: the reference built from streamed setpoints, and PX4's rules for the stream.

No I/O: the ground-station link decodes SET_POSITION_TARGET_LOCAL_NED /
GLOBAL_INT into a :class:`Setpoint` (world NED, NaN = not given, per axis, as
PX4's ``TrajectorySetpoint``) and pushes it with the autopilot time of its
arrival into the :class:`SetpointStream`.

PX4's rules, in autopilot time (so they scale with the lockstep speed-up):

- OFFBOARD is entered only while setpoints stream at >= 2 Hz: the latest no
  older than ``MAX_GAP_S`` (the 2 Hz period) nor than COM_OF_LOSS_T;
  otherwise the request is refused (PX4 answers TEMPORARILY_REJECTED) and
  says why. PX4's documentation asks for the stream "before" the switch; its
  check (commander's offboardCheck) only asks for a setpoint within
  COM_OF_LOSS_T, so a client that sends one setpoint and switches at once
  (MAVSDK's ``set_position_ned`` then ``start``) is taken, here as there.
  A gap over COM_OF_LOSS_T starts a new stream for the P estimator (a
  shorter one, a client's hiccup, is differentiated across).
- In OFFBOARD, no setpoint for COM_OF_LOSS_T is an offboard loss: the
  failsafe (``autopilot.safety.failsafe``) takes the COM_OBL_RC_ACT action.

The reference (:class:`OffboardPlan`), per axis, from the latest setpoint,
arrived ``tau`` seconds ago (tau at most COM_OF_LOSS_T):

- position given: x = x_sp + v_sp tau + a_sp tau^2 / 2 (v_sp, a_sp taken as 0
  where not given), v = v_sp + a_sp tau: a stream of position and velocity is
  flown as the path between its samples, not as a staircase;
- velocity given, no position: v = v_sp + a_sp tau, and x is the estimated
  position, so the laws' position term is 0 and they control the velocity
  alone (PX4's velocity control has no position loop either; a position
  loop chasing an integrated point would overshoot the velocity asked);
- acceleration only: v integrated from it, x the estimated position;
- nothing: the axis holds where it was last.

Acceleration feeds forward where given (0 elsewhere); yaw is the setpoint's
(plus yaw rate x tau), integrated from a yaw rate alone, else held. The
laws see the position at most ``CARROT_XY_M`` / ``CARROT_Z_M`` from the
estimated position (ours: PX4 limits the velocity its position loop asks,
our laws have no such limit, so a far target is approached, not jumped to).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.types import Reference, State
from autopilot.flight.offboard_index import SetpointIndex

__all__ = [
    "CARROT_XY_M",
    "CARROT_Z_M",
    "MAX_GAP_S",
    "OffboardPlan",
    "Setpoint",
    "SetpointStream",
]

#: the longest gap [s, autopilot time] between setpoints of a live stream: PX4's 2 Hz
MAX_GAP_S = 0.5
#: the farthest [m] the laws' position reference is from the estimate, horizontally
#: and vertically (ours; the steady approach speed is then kp d / kd: 6.3 m/s and
#: 4.5 m/s with the paper's Euler gains, 3.1 m/s with the tuned ones)
CARROT_XY_M = 2.0
CARROT_Z_M = 1.5


def _nan3() -> np.ndarray:
    return np.full(3, np.nan)


@dataclass(frozen=True)
class Setpoint:
    """One streamed setpoint, world NED; NaN marks what was not given."""

    position: np.ndarray = field(default_factory=_nan3)  # (3,) [m]
    velocity: np.ndarray = field(default_factory=_nan3)  # (3,) [m/s]
    acceleration: np.ndarray = field(default_factory=_nan3)  # (3,) [m/s^2]
    yaw: float = math.nan  # [rad], 0 = north
    yaw_rate: float = math.nan  # [rad/s]

    def key(self) -> bytes:
        """Its content, as bytes (two setpoints with equal keys ask the same)."""
        return np.concatenate([self.position, self.velocity, self.acceleration,
                               [self.yaw, self.yaw_rate]]).tobytes()  # fmt: skip


class SetpointStream:
    """The setpoints received, as PX4 judges the stream; the latest and its time.

    ``loss_s`` is COM_OF_LOSS_T [s] (set from the parameters); ``index``, if
    given, estimates P from the stream (:class:`SetpointIndex`).
    """

    def __init__(self, index: SetpointIndex | None = None, loss_s: float = 1.0) -> None:
        self.index = index
        self.loss_s = loss_s
        self.latest: Setpoint | None = None
        self.t_latest = -math.inf  # arrival [s, autopilot time] of the latest
        self.received = 0

    def push(self, t: float, sp: Setpoint) -> None:
        """A setpoint arrived at autopilot time ``t`` [s]."""
        if t - self.t_latest > self.loss_s and self.index is not None:
            self.index.reset()  # a new stream: the old one's history is no path
        self.latest, self.t_latest = sp, t
        self.received += 1
        if self.index is not None:
            self.index.add(t, sp.position, sp.velocity, sp.acceleration, sp.key())

    def age(self, t: float) -> float:
        """Seconds since the latest setpoint (inf: none yet)."""
        return t - self.t_latest

    def unavailable(self, t: float) -> str | None:
        """Why OFFBOARD cannot be entered at ``t`` [s] (None: it can)."""
        age = self.age(t)
        if self.latest is None:
            return "no offboard setpoints"
        if age > min(self.loss_s, MAX_GAP_S):
            return f"no offboard setpoint for {age:.1f} s (2 Hz needed)"
        return None


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class OffboardPlan:
    """The reference of OFFBOARD, from the stream's latest setpoint (module docstring).

    ``x0`` [m] and ``yaw0`` [rad] are where an axis given nothing holds until it
    is given something; ``t0`` [s] is the time of entry. The velocity and the
    acceleration the laws are given are at most ``max_speed_m_s`` and
    ``max_accel_m_s2`` in magnitude (PX4 limits them too: MPC_XY_VEL_MAX...).
    """

    duration_s = math.inf  # flown until another mode is asked for

    def __init__(self, stream: SetpointStream, x0: np.ndarray, yaw0: float, t0: float,
                 max_speed_m_s: float = math.inf,
                 max_accel_m_s2: float = math.inf) -> None:  # fmt: skip
        self.stream = stream
        self.max_speed, self.max_accel = max_speed_m_s, max_accel_m_s2
        self.x = np.array(x0, dtype=float)
        self.v = np.zeros(3)
        self.yaw = float(yaw0)
        self._t = t0

    def reference(self, t: float, state: State) -> Reference:
        """The reference at autopilot time ``t`` [s] for the vehicle at ``state``."""
        dt = min(max(t - self._t, 0.0), self.stream.loss_s)  # (entered disarmed: a long gap)
        self._t = t
        sp = self.stream.latest
        if sp is None:
            return Reference.of(self.x, yaw=self.yaw)
        tau = min(max(t - self.stream.t_latest, 0.0), self.stream.loss_s)
        p_on, v_on, a_on = (np.isfinite(q) for q in (sp.position, sp.velocity, sp.acceleration))
        a = _cap(np.where(a_on, sp.acceleration, 0.0), self.max_accel)
        v_sp = _cap(np.where(v_on, sp.velocity, 0.0), self.max_speed)
        v = np.where(p_on | v_on, v_sp + a * tau, np.where(a_on, self.v + a * dt, 0.0))
        v = _cap(v, self.max_speed)
        here = np.asarray(state.x, dtype=float)
        x_sp = np.where(p_on, sp.position, 0.0) + v_sp * tau + 0.5 * a * tau**2
        x = _limit(np.where(p_on, x_sp, np.where(v_on | a_on, here, self.x)), here)
        self.x, self.v = x, v
        rate = sp.yaw_rate if math.isfinite(sp.yaw_rate) else 0.0
        if math.isfinite(sp.yaw):
            self.yaw = _wrap(sp.yaw + rate * tau)
        else:
            self.yaw = _wrap(self.yaw + rate * dt)
        return Reference.of(x, v, a, (0.0, 0.0, 0.0), self.yaw, rate)


def _cap(vec: np.ndarray, most: float) -> np.ndarray:
    """``vec`` scaled down to magnitude ``most`` if it is longer."""
    norm = float(np.linalg.norm(vec))
    return vec * (most / norm) if norm > most else vec


def _limit(x: np.ndarray, at: np.ndarray) -> np.ndarray:
    """``x`` [m] moved to within the carrot distances of ``at`` [m] (NED)."""
    d = x - at
    horiz = math.hypot(d[0], d[1])
    if horiz > CARROT_XY_M:
        d[0:2] *= CARROT_XY_M / horiz
    d[2] = min(max(d[2], -CARROT_Z_M), CARROT_Z_M)
    return at + d
