"""The flight manager: modes, the reference each mode flies, mission progress, landing.

No I/O, no geodesy: a mission arrives as :class:`MissionStep` s already in
local NED (the GCS link converts), requests arrive from the link or the
flight itself, and every step returns the reference to fly plus what
happened (mode changes, mission items reached).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.control.types import Reference, State
from autopilot.flight.modes import Mode, Request, next_mode
from autopilot.flight.planner import Hold, MissionPlan, PointToPoint, plan_mission

__all__ = ["FlightManager", "MissionStep", "StepReport"]

LANDED_ALT_M = 0.15
LANDED_SPEED_M_S = 0.25
LANDED_FOR_S = 1.0
DESCENT_M_S = 0.7
CLIMB_M_S = 1.5


@dataclass(frozen=True)
class MissionStep:
    """One mission item, in local terms: kind, NED point (or None), seq, value."""

    kind: str  # takeoff | waypoint | loiter | land | rtl | speed
    seq: int
    point: np.ndarray | None = None
    value: float = 0.0  # speed [m/s] for 'speed', seconds for 'loiter'/'waypoint' hold


@dataclass
class StepReport:
    """What happened this step."""

    mode_changed: Mode | None = None
    reached: list[int] = field(default_factory=list)  # mission seqs reached
    landed: bool = False
    notes: list[str] = field(default_factory=list)


class FlightManager:
    """Flight modes over references (see :mod:`autopilot.flight.modes`)."""

    def __init__(
        self, takeoff_alt_m: float, default_speed_m_s: float, max_accel_m_s2: float
    ) -> None:
        self.takeoff_alt_m = takeoff_alt_m
        self.speed = default_speed_m_s
        self.max_accel = max_accel_m_s2
        self.mode = Mode.STANDBY
        self.mission: list[MissionStep] = []
        self._plan: Hold | PointToPoint | MissionPlan | None = None
        self._t0 = 0.0
        self._targets: list[tuple[float, int]] = []  # (plan time, seq) still to reach
        self._after_mission: Request | None = None
        self._landed_since: float | None = None
        self.home = np.zeros(3)
        self._notes: list[str] = []

    # -- requests ------------------------------------------------------------
    def request(self, req: Request, t: float, state: State | None) -> str | None:
        """Carry out ``req`` at time ``t``; None if done, else why not."""
        new = next_mode(self.mode, req)
        if new is None:
            return f"{req.value} is not possible in {self.mode.value}"
        if state is None:
            return "no state estimate yet"
        if new is Mode.MISSION and not any(s.point is not None for s in self.mission):
            return "no mission"
        self._enter(new, t, state)
        return None

    def _enter(self, mode: Mode, t: float, state: State) -> None:
        x = np.array(state.x, dtype=float)
        self.mode, self._t0, self._targets, self._after_mission = mode, t, [], None
        self._landed_since = None
        if mode is Mode.TAKEOFF:
            self._plan = PointToPoint(x, np.array([x[0], x[1], -self.takeoff_alt_m]), CLIMB_M_S)
        elif mode is Mode.HOLD:
            self._plan = Hold(x)
        elif mode is Mode.LAND:
            ground = np.array([x[0], x[1], 0.3])  # a little below: press into the ground
            self._plan = PointToPoint(x, ground, DESCENT_M_S)
        elif mode is Mode.RTL:
            self._plan = PointToPoint(x, np.array([self.home[0], self.home[1], x[2]]), self.speed)
        elif mode is Mode.MISSION:
            self._plan = self._mission_plan(x)
        elif mode is Mode.STANDBY:
            self._plan = None

    def _mission_plan(self, x: np.ndarray) -> MissionPlan:
        points = [x]
        speeds: list[float] = []
        seqs = [-1]
        speed = self.speed
        on_ground = x[2] > -0.3
        first = next((st for st in self.mission if st.point is not None), None)
        if on_ground and first is not None and first.kind != "takeoff":
            # climb straight up to the first item's altitude before heading there
            points.append(np.array([x[0], x[1], float(first.point[2])]))  # type: ignore[index]
            speeds.append(CLIMB_M_S)
            seqs.append(-1)
        for step in self.mission:
            if step.kind == "speed":
                speed = step.value
                continue
            if step.kind == "rtl":
                self._after_mission = Request.RTL
                break
            if step.point is None:
                continue
            p = np.array(step.point, dtype=float)
            if step.kind == "takeoff":
                p = np.array([x[0], x[1], p[2]]) if on_ground else p
            points.append(p)
            speeds.append(CLIMB_M_S if step.kind == "takeoff" else speed)
            seqs.append(step.seq)
            if step.kind == "land":
                self._after_mission = Request.LAND
                break
        plan = plan_mission(points, speeds, self.max_accel)
        self._targets = [(float(tm), s) for tm, s in zip(plan.times, seqs, strict=False) if s >= 0]
        if plan.slowed_by > 1.01:
            self._notes.append(f"mission slowed x{plan.slowed_by:.2f}: over "
                               f"{self.max_accel:g} m/s^2 as asked")  # fmt: skip
        return plan

    # -- each step -------------------------------------------------------------
    def reference(self, t: float, state: State) -> tuple[Reference, StepReport]:
        rep = StepReport(notes=self._notes)
        self._notes = []
        plan = self._plan
        if plan is None:
            return Reference.of(np.array(state.x)), rep
        tr = t - self._t0
        while self._targets and tr >= self._targets[0][0] - 1e-9:
            rep.reached.append(self._targets.pop(0)[1])
        if self.mode is Mode.LAND:
            alt = -float(state.x[2])
            slow = abs(float(state.v[2])) < LANDED_SPEED_M_S
            if alt < LANDED_ALT_M and slow:
                self._landed_since = self._landed_since if self._landed_since is not None else t
                if t - self._landed_since >= LANDED_FOR_S:
                    self.mode, self._plan = Mode.STANDBY, None
                    rep.mode_changed, rep.landed = Mode.STANDBY, True
                    return Reference.of(np.array(state.x)), rep
            else:
                self._landed_since = None
        elif tr > plan.duration_s and self.mode in (Mode.TAKEOFF, Mode.MISSION, Mode.RTL):
            follow = self._after_mission if self.mode is Mode.MISSION else None
            new = next_mode(self.mode, follow or Request.DONE)
            if new is not None:
                self._enter(new, t, state)
                rep.mode_changed = new
                plan = self._plan
                tr = 0.0
        if plan is None:
            return Reference.of(np.array(state.x)), rep
        return plan.at(tr), rep
