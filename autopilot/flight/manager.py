"""The flight manager: modes, the reference each mode flies, mission progress, landing.

No I/O, no geodesy: a mission arrives as :class:`MissionStep` s already in
local NED (the GCS link converts), requests arrive from the link or the
flight itself, and every step returns the reference to fly plus what
happened (mode changes, mission items reached).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.types import Reference, State
from autopilot.flight.goto import GotoPlan
from autopilot.flight.modes import Mode, Request, next_mode
from autopilot.flight.offboard import OffboardPlan, SetpointStream
from autopilot.flight.planner import Hold, MissionPlan, PlanError, PointToPoint, plan_mission

__all__ = ["FlightManager", "MissionStep", "StepReport"]

MAX_SPEED_M_S = 20.0  # the fastest a DO_CHANGE_SPEED may ask
LANDED_ALT_M = 0.15
LANDED_SPEED_M_S = 0.25
LANDED_FOR_S = 1.0
DESCENT_M_S = 0.7
CLIMB_M_S = 1.5
#: acceptance radius of a waypoint whose item gives none (PX4's NAV_ACC_RAD default)
DEFAULT_ACCEPT_M = 10.0


@dataclass(frozen=True)
class MissionStep:
    """One mission item, in local terms: kind, NED point (or None), seq, value."""

    kind: str  # takeoff | waypoint | loiter | land | rtl | speed
    seq: int
    point: np.ndarray | None = None
    value: float = 0.0  # speed [m/s] for 'speed', seconds for 'loiter'/'waypoint' hold
    accept_m: float = 0.0  # waypoint acceptance radius [m] (0: DEFAULT_ACCEPT_M)


@dataclass(frozen=True)
class _Target:
    """A mission item still to reach: when the plan gets there, where, how close."""

    t: float  # plan time [s]
    seq: int
    point: np.ndarray
    radius_m: float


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
        self, takeoff_alt_m: float, default_speed_m_s: float, max_accel_m_s2: float,
        max_jerk_m_s3: float = math.inf, setpoints: SetpointStream | None = None,
    ) -> None:  # fmt: skip
        self.takeoff_alt_m = takeoff_alt_m
        self.speed = default_speed_m_s
        self.max_accel = max_accel_m_s2
        self.max_jerk = max_jerk_m_s3  # what a mission's reference may ask [m/s^3]
        self.mode = Mode.STANDBY
        self.mission: list[MissionStep] = []
        self._plan: Hold | PointToPoint | MissionPlan | GotoPlan | OffboardPlan | None = None
        #: the OFFBOARD setpoints (the ground-station link pushes them)
        self.setpoints = setpoints if setpoints is not None else SetpointStream()
        self._t0 = 0.0
        self._targets: list[_Target] = []  # items still to reach, in order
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
        if new is Mode.OFFBOARD and (why := self.setpoints.unavailable(t)) is not None:
            return why
        try:
            self._enter(new, t, state)
        except PlanError as exc:  # a mission the planner cannot fly is refused, and says why
            return f"mission cannot be flown: {exc}"
        return None

    def _enter(self, mode: Mode, t: float, state: State) -> None:
        """Switch to ``mode``; a MISSION the planner cannot fly raises PlanError, and
        then nothing has changed."""
        x = np.array(state.x, dtype=float)
        if mode is Mode.MISSION:
            plan = self._mission_plan(x)  # first: it may raise
            self.mode, self._t0, self._plan, self._landed_since = mode, t, plan, None
            return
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
        elif mode is Mode.OFFBOARD:
            # the fastest a DO_CHANGE_SPEED may ask; the lateral acceleration the thrust allows
            self._plan = OffboardPlan(self.setpoints, x, state.euler()[2], t, MAX_SPEED_M_S,
                                      2.0 * self.max_accel)  # fmt: skip
        elif mode is Mode.STANDBY:
            self._plan = None

    def reposition(self, point: np.ndarray, speed_m_s: float, yaw: float | None, t: float,
                   state: State | None) -> str | None:  # fmt: skip
        """Go to: fly to ``point`` [m, NED] at ``speed_m_s`` (not > 0: the speed in
        force), heading ``yaw`` [rad] (None: keep), and hold there (HOLD mode), from
        the reference now flown. None if done, else why not."""
        if self.mode is Mode.STANDBY or next_mode(self.mode, Request.HOLD) is None:
            return f"go to is not possible in {self.mode.value}"
        if state is None:
            return "no state estimate yet"
        if self._plan is None or isinstance(self._plan, OffboardPlan):
            now = Reference.of(np.array(state.x), np.array(state.v))  # from where it flies
        else:
            now = self._plan.at(t - self._t0)
        speed = speed_m_s if math.isfinite(speed_m_s) and speed_m_s > 0.0 else self.speed
        yaw0 = state.euler()[2]
        try:
            yaw1 = yaw0 if yaw is None else yaw
            plan = GotoPlan(np.array(now.x), np.array(now.x_dot), np.array(now.x_ddot), point,
                            min(speed, MAX_SPEED_M_S), yaw0, yaw1, self.max_accel,
                            self.max_jerk)  # fmt: skip
        except PlanError as exc:
            return f"go to cannot be flown: {exc}"
        self.mode, self._t0, self._plan, self._targets = Mode.HOLD, t, plan, []
        self._after_mission, self._landed_since = None, None
        return None

    def change_speed(self, speed_m_s: float, t: float) -> str | None:
        """DO_CHANGE_SPEED as a command: the speed from now on; a mission in flight is
        replanned from where its reference is, at its velocity and acceleration, so
        the reference stays smooth. None if done, else why not."""
        if not (math.isfinite(speed_m_s) and 0.1 <= speed_m_s <= MAX_SPEED_M_S):
            return f"speed {speed_m_s:g} m/s out of range (0.1-{MAX_SPEED_M_S:g})"
        plan = self._plan
        if self.mode is Mode.MISSION and isinstance(plan, MissionPlan) and self._targets:
            ref = plan.at(t - self._t0)
            try:
                self._plan = self._mission_plan(
                    np.array(ref.x),
                    from_seq=self._targets[0].seq,
                    speed=speed_m_s,
                    start=(np.array(ref.x_dot), np.array(ref.x_ddot)),
                )
            except PlanError as exc:  # the plan in force stays
                return f"mission cannot be replanned at {speed_m_s:g} m/s: {exc}"
            self._t0 = t
        self.speed = speed_m_s
        return None

    def _mission_plan(
        self,
        x: np.ndarray,
        from_seq: int = -1,
        speed: float | None = None,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> MissionPlan:
        """The plan from ``x`` through the mission items from ``from_seq`` on (a
        replan starts at ``speed`` with the ``start`` velocity and acceleration);
        sets the targets, what follows the mission and the notes only once it exists
        (PlanError leaves them as they were)."""
        points = [x]
        speeds: list[float] = []
        holds = [0.0]
        seqs = [-1]
        radii = [0.0]
        after: Request | None = None
        speed = self.speed if speed is None else speed
        on_ground = x[2] > -0.3 and start is None
        first = next((st for st in self.mission if st.point is not None), None)
        if on_ground and first is not None and first.kind != "takeoff":
            # climb straight up to the first item's altitude before heading there
            points.append(np.array([x[0], x[1], float(first.point[2])]))  # type: ignore[index]
            speeds.append(CLIMB_M_S)
            holds.append(0.0)
            seqs.append(-1)
            radii.append(0.0)
        for step in self.mission:
            if step.seq < from_seq:
                continue
            if step.kind == "speed":
                speed = step.value
                continue
            if step.kind == "rtl":
                after = Request.RTL
                break
            if step.point is None:
                continue
            p = np.array(step.point, dtype=float)
            if step.kind == "takeoff":
                p = np.array([x[0], x[1], p[2]]) if on_ground else p
            elif step.kind == "land":  # fly over the landing point; LAND mode descends
                p = np.array([p[0], p[1], points[-1][2]])
            points.append(p)
            speeds.append(CLIMB_M_S if step.kind == "takeoff" else speed)
            holds.append(step.value if step.kind in ("waypoint", "loiter") else 0.0)
            seqs.append(step.seq)
            radii.append(step.accept_m if step.accept_m > 0.0 else DEFAULT_ACCEPT_M)
            if step.kind == "land":
                after = Request.LAND
                break
        v0, a0 = start if start is not None else (None, None)
        plan = plan_mission(points, speeds, self.max_accel, holds, v0, a0, self.max_jerk)
        self._after_mission = after
        self._targets = [
            _Target(float(tm), sq, np.asarray(pt, float), r)
            for tm, sq, pt, r in zip(plan.times, seqs, points, radii, strict=True)
            if sq >= 0
        ]
        for run in plan.slowed():
            # leg i ends at point i + 1: name the items by their seq
            lo, hi = seqs[plan.kept[run.first + 1]], seqs[plan.kept[run.last + 1]]
            items = f"item {hi}" if lo == hi else f"items {lo}-{hi}"
            self._notes.append(  # within one 50-character STATUSTEXT
                f"{items} slowed x{run.factor:.2f} "
                f"(asked {run.asked_m_s2:.0f} m/s2 {run.asked_m_s3:.0f} m/s3)"
            )
        return plan

    def _check_targets(self, tr: float, state: State, rep: StepReport) -> None:
        """Items whose time has come are reached once the vehicle is within their
        acceptance radius; one still outside it when the next item's time (or the
        plan's end) comes is reported missed, with how close it came."""
        x = np.asarray(state.x, dtype=float)
        while self._targets and tr >= self._targets[0].t - 1e-9:
            target = self._targets[0]
            miss = float(np.linalg.norm(x - target.point))
            if miss <= target.radius_m:
                rep.reached.append(self._targets.pop(0).seq)
                continue
            due = self._targets[1].t if len(self._targets) > 1 else self._plan_end()
            if tr < due:
                break
            self._targets.pop(0)
            rep.notes.append(
                f"item {target.seq} missed: {miss:.1f} m away, "
                f"acceptance radius {target.radius_m:g} m"
            )

    def _plan_end(self) -> float:
        return self._plan.duration_s if self._plan is not None else 0.0

    # -- each step -------------------------------------------------------------
    def reference(self, t: float, state: State) -> tuple[Reference, StepReport]:
        rep = StepReport(notes=self._notes)
        self._notes = []
        plan = self._plan
        if plan is None:
            return Reference.of(np.array(state.x)), rep
        if isinstance(plan, OffboardPlan):
            return plan.reference(t, state), rep
        tr = t - self._t0
        self._check_targets(tr, state, rep)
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
        if isinstance(plan, OffboardPlan):  # entered just now (no mode does that yet)
            return plan.reference(t, state), rep
        return plan.at(tr), rep
