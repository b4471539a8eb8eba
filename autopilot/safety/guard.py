"""The safety layer of one autopilot: pre-arm checks, failsafes, pre-flight auto-disarm.

Glue between the plain tables (:mod:`autopilot.safety.prearm`,
:mod:`autopilot.safety.failsafe`), the autopilot core and the parameters (read
typed, from the store's current preset: ``preset.safety``); no I/O.
``autopilot serve`` calls :meth:`SafetyGuard.step` every control step (and
once when the sensors go silent) and sends what it returns as STATUSTEXT,
prints it and logs it as an event.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from autopilot.core import Autopilot
from autopilot.flight.modes import Mode, Request
from autopilot.parameters import ParameterStore
from autopilot.safety.failsafe import Action, FailsafeMachine, Inputs
from autopilot.safety.prearm import ArmState, first_failure

__all__ = ["GCS_WALL_FLOOR_S", "Notice", "SafetyGuard", "gcs_silence"]

#: a GCS link is lost only after this much wall time too: a 1 Hz ground station
#: at a high lockstep speed-up sends a heartbeat every speed-up seconds of sim time
GCS_WALL_FLOOR_S = 2.0
PREARM_PERIOD_S = 0.5  # sim seconds between pre-arm evaluations for SYS_STATUS
# MAV_SEVERITY values (numbers of the MAVLink enum; this module imports no transport)
CRITICAL, WARNING, NOTICE = 2, 4, 5
_RANK = {Mode.HOLD: Action.HOLD, Mode.RTL: Action.RTL, Mode.LAND: Action.LAND}
_REQUEST = {Action.HOLD: Request.HOLD, Action.RTL: Request.RTL, Action.LAND: Request.LAND}


@dataclass(frozen=True)
class Notice:
    """Something to tell the ground station and the log (sim time ``t`` [s])."""

    t: float
    severity: int  # MAV_SEVERITY
    text: str  # at most 50 characters (one STATUSTEXT)
    kind: str  # failsafe | cleared | disarm


def gcs_silence(t: float, heartbeat_t: float | None, wall_silent_s: float) -> float | None:
    """Sim seconds since the last GCS heartbeat (None: none yet; 0 under the wall floor)."""
    if heartbeat_t is None:
        return None
    return max(0.0, t - heartbeat_t) if wall_silent_s >= GCS_WALL_FLOOR_S else 0.0


def worst_ratio(ap: Autopilot) -> float:
    """The largest innovation test ratio of the EKF's aiding sensors (0 before alignment)."""
    if not ap.estimator.aligned:
        return 0.0
    return max((s.test_ratio for s in ap.estimator.ekf.stats.values()), default=0.0)


class SafetyGuard:
    """Pre-arm checks and failsafes for one :class:`Autopilot`, set by one parameter store."""

    def __init__(self, store: ParameterStore) -> None:
        self.store = store
        self.machine = FailsafeMachine()
        self._prearm_t = -math.inf
        self._prearm: str | None = "not checked yet"
        self._mission_key: tuple[int, int] = (-1, -1)
        self._mission_problem: str | None = None
        #: how far [m] a NED point is outside the uploaded fence areas (None: no area)
        self.fence: Callable[[Any], float] | None = None

    # -- pre-arm ---------------------------------------------------------------
    def mission_problem(self, missions: Any) -> str | None:
        """Why the stored mission cannot be flown under the current limits (cached)."""
        key = (missions.version, self.store.version)
        if key != self._mission_key:
            code, reason = missions.check()
            self._mission_problem, self._mission_key = (reason if code else None), key
        return self._mission_problem

    def prearm(self, ap: Autopilot, sensors_up: bool, gps_fix: int, missions: Any,
               battery: float | None, missing: tuple[str, ...] = ()) -> str | None:  # fmt: skip
        """Why arming is refused now, or None (``missing``: the sensors that stopped)."""
        est, p = ap.estimator, self.store.preset
        state = ArmState(
            sensors_up=sensors_up, aligned=est.aligned, converged=est.converged,
            worst_ratio=worst_ratio(ap), ratio_limit=p.estimator.unhealthy_ratio,
            gps_fix=gps_fix, mission_problem=self.mission_problem(missions), battery=battery,
            battery_low=p.safety.bat_low, missing=missing,
            stuck=tuple(k.value for k, c in est.stuck.items() if c.stuck),
        )  # fmt: skip
        return first_failure(state)

    def prearm_ok(self, t: float, *args: Any) -> bool:
        """:meth:`prearm` passes (re-evaluated every ``PREARM_PERIOD_S`` of sim time)."""
        if t - self._prearm_t >= PREARM_PERIOD_S or t < self._prearm_t:
            self._prearm, self._prearm_t = self.prearm(*args), t
        return self._prearm is None

    # -- in flight ---------------------------------------------------------------
    def blocks(self, req: Request) -> str | None:
        """Why a ground-station mode request is refused while a failsafe is active."""
        strongest = self.machine.strongest
        if strongest is None or strongest < Action.HOLD:
            return None
        wanted = {Request.HOLD: Action.HOLD, Request.RTL: Action.RTL, Request.LAND: Action.LAND}
        if wanted.get(req, Action.WARN) >= strongest:
            return None
        names = ", ".join(n for n, a in self.machine.active.items() if a >= Action.HOLD)
        return f"failsafe active ({names})"

    def step(self, ap: Autopilot, inp: Inputs) -> list[Notice]:
        """Auto-disarm on the ground, failsafes in flight; what to announce."""
        t = inp.t
        if not ap.armed:
            self.machine.reset()
            return []
        if ap.mode is Mode.STANDBY:  # armed on the ground
            self.machine.reset()
            limit = self.store.preset.safety.disarm_preflight_s
            if limit > 0 and ap.t_arm is not None and t - ap.t_arm >= limit:
                ap.disarm()
                return [Notice(t, WARNING, f"auto-disarmed: no takeoff in {limit:g} s", "disarm")]
            return []
        if ap.manager is None:  # a named reference: no modes to switch to
            return []
        out = []
        for ch in self.machine.update(inp, self.store.preset):
            if not ch.triggered:
                out.append(Notice(t, NOTICE, ch.text, "cleared"))
                continue
            req = _REQUEST.get(ch.action)
            text = f"Failsafe: {ch.text}: {ch.action.label}"
            if req is not None and ch.action > _RANK.get(ap.mode, Action.WARN):
                why = ap.request(req, t)
                text += f" (refused: {why})" if why else ""
            out.append(Notice(t, CRITICAL if req else WARNING, text[:50], "failsafe"))
        return out

    def inputs(self, ap: Autopilot, t: float, gcs_silent_s: float | None,
               sensors_silent_s: float, battery: float | None,
               gps_silent_s: float = 0.0) -> Inputs:  # fmt: skip
        """The failsafe inputs at sim time ``t`` from the autopilot's estimate."""
        x = ap.estimate.x if ap.estimate is not None else (0.0, 0.0, 0.0)
        out_m = self.fence(x) if self.fence is not None else -math.inf
        stream = ap.manager.setpoints if ap.manager is not None else None
        return Inputs(t=t, gcs_silent_s=gcs_silent_s, sensors_silent_s=sensors_silent_s,
                      worst_ratio=worst_ratio(ap), distance_m=math.hypot(x[0], x[1]),
                      altitude_m=-float(x[2]), battery=battery, fence_out_m=out_m,
                      in_offboard=ap.mode is Mode.OFFBOARD,
                      offboard_age_s=stream.age(t) if stream is not None else math.inf,
                      gps_silent_s=gps_silent_s)  # fmt: skip
