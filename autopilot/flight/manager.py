"""The flight manager: modes, the reference each mode flies, mission progress, landing.

No I/O, no geodesy: a mission arrives as :class:`MissionStep` s already in
local NED (the GCS link converts), requests arrive from the link or the
flight itself, and every step returns the reference to fly plus what
happened (mode changes, mission items reached, the item now current, the
mission's end).

Mission progress, as PX4's navigator reports it:

- the steps are flown in their flight order (DO_JUMP followed with its
  repeat count, :mod:`autopilot.flight.sequence`), from the item set
  current (a MISSION_SET_CURRENT), resumed where it stopped after a pause,
  restarted from the first item once it was flown to its end;
- every item is reported reached once: a position item within its
  acceptance radius, NAV_DELAY when its time on the previous point is over,
  an instant item (DO_CHANGE_SPEED, DO_SET_ACTUATOR, COMPONENT_ARM_DISARM)
  when the item before it is done (the caller carries out what it asks),
  NAV_RETURN_TO_LAUNCH when the return begins (the mission ends there, as in
  PX4), NAV_LAND at touchdown;
- items after a NAV_LAND run on the ground, motors idle (``idle``), up to the
  next position item: a NAV_DELAY waits there, a COMPONENT_ARM_DISARM can
  disarm; then the vehicle is landed (and disarms if still armed);
- ``mission_finished`` is set when the last item of the order is done (or
  the return begins), ``mission_started`` when the mission first flies.

RTL goes to the nearest of home and the rally points (``rally``, NED),
horizontally from where the vehicle is (PX4's RTL_TYPE 0), then lands there.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.types import Reference, State
from autopilot.flight.brake import Braked, BrakeLimits, Plan
from autopilot.flight.descent import Descent, DescentSpeeds
from autopilot.flight.goto import GotoPlan
from autopilot.flight.land_detector import LandDetector
from autopilot.flight.modes import Mode, Request, next_mode
from autopilot.flight.offboard import OffboardPlan, SetpointStream
from autopilot.flight.planner import Hold, MissionPlan, PlanError, PointToPoint, plan_mission
from autopilot.flight.sequence import Jump, OrderError, flight_order
from mavcontract.presets import MissionParams, SimParams

__all__ = ["FlightManager", "MissionStep", "StepReport"]

MAX_SPEED_M_S = 20.0  # the fastest a DO_CHANGE_SPEED may ask
CLIMB_M_S = 1.5
#: acceptance radius of a waypoint whose item gives none (PX4's NAV_ACC_RAD default)
DEFAULT_ACCEPT_M = 10.0


@dataclass(frozen=True)
class MissionStep:
    """One mission item, in local terms: kind, NED point (or None), seq, value."""

    kind: str  # takeoff | waypoint | loiter | land | rtl | speed | delay | jump | actuator | arm
    seq: int
    point: np.ndarray | None = None
    #: speed [m/s] for 'speed', seconds for 'loiter'/'waypoint' hold and 'delay',
    #: the repeat count of a 'jump', 1 arm / 0 disarm for 'arm'
    value: float = 0.0
    accept_m: float = 0.0  # waypoint acceptance radius [m] (0: DEFAULT_ACCEPT_M)
    target: int = -1  # the seq a 'jump' goes to


#: steps that take no time and have no position: reached when the item before is done
INSTANT_KINDS = {"speed", "actuator", "arm"}


@dataclass(frozen=True)
class _Target:
    """A mission item still to reach: when the plan gets there, where, how close."""

    t: float  # plan time [s]
    seq: int
    point: np.ndarray
    radius_m: float  # inf: reached when its time comes (delays, instant items)
    k: int = -1  # its index in the flight order


@dataclass
class StepReport:
    """What happened this step."""

    mode_changed: Mode | None = None
    reached: list[int] = field(default_factory=list)  # mission seqs reached
    landed: bool = False
    notes: list[str] = field(default_factory=list)
    current: int | None = None  # the mission item now current (None: unchanged)
    finished: bool = False  # the mission was flown to its end on this step


class FlightManager:
    """Flight modes over references (see :mod:`autopilot.flight.modes`)."""

    def __init__(
        self, takeoff_alt_m: float, default_speed_m_s: float, max_accel_m_s2: float,
        max_jerk_m_s3: float = math.inf, setpoints: SetpointStream | None = None,
        descent: DescentSpeeds | None = None, ts_s: float = SimParams.ts_s,
        brake: BrakeLimits | None = None,
    ) -> None:  # fmt: skip
        self.takeoff_alt_m = takeoff_alt_m
        #: LAND's descent speeds by height (PX4's parameters; their defaults if not given)
        self.descent = DescentSpeeds.of(MissionParams()) if descent is None else descent
        self.brake = BrakeLimits.of(MissionParams()) if brake is None else brake
        self.ts_s = ts_s  # the control step [s]: the grid LAND's descent is computed on
        self.speed = default_speed_m_s
        self.max_accel = max_accel_m_s2
        self.max_jerk = max_jerk_m_s3  # what a mission's reference may ask [m/s^3]
        self.mode = Mode.STANDBY
        self._mission: list[MissionStep] = []
        self.rally: list[np.ndarray] = []  # rally points, NED [m]
        self.start_seq = 0  # the item a mission starts at (MISSION_SET_CURRENT)
        self.mission_started = False
        self.mission_finished = False
        self._order: list[MissionStep] | None = None  # flight order (None: build at start)
        self._k = 0  # index in the order of the next item to reach
        self._land_k: int | None = None  # the order index of the NAV_LAND flown to
        self._ground = False  # running the items after a NAV_LAND, motors idle
        self._mission_land = False  # the LAND flown is the mission's NAV_LAND
        self._current: int | None = None  # to report
        self._finished_now = False
        self._plan: Hold | PointToPoint | Braked | MissionPlan | GotoPlan | OffboardPlan | None = (
            None
        )
        #: the OFFBOARD setpoints (the ground-station link pushes them)
        self.setpoints = setpoints if setpoints is not None else SetpointStream()
        self._t0 = 0.0
        self._targets: list[_Target] = []  # items still to reach, in order
        self._after_mission: Request | None = None
        self._land = LandDetector()
        #: the last step's collective thrust over the weight (the core sets it)
        self.thrust_share = 1.0
        self.home = np.zeros(3)
        self._notes: list[str] = []

    @property
    def mission(self) -> list[MissionStep]:
        """The mission's steps, in item order; a new one is flown from its start item."""
        return self._mission

    @mission.setter
    def mission(self, steps: list[MissionStep]) -> None:
        self._mission = list(steps)
        self._order, self.mission_started, self.mission_finished = None, False, False
        self.start_seq = 0

    def set_start(self, seq: int) -> None:
        """MISSION_SET_CURRENT: the next mission start (or the one in flight) goes from ``seq``."""
        self.start_seq, self._order, self.mission_finished = seq, None, False

    def request_restart(self, t: float, state: State) -> str | None:
        """Fly the mission from its start item now (a current item set in flight)."""
        try:
            self._enter(Mode.MISSION, t, state)
        except PlanError as exc:
            return f"mission cannot be flown: {exc}"
        return None

    @property
    def current_seq(self) -> int:
        """The mission item now current: the next to reach (the last, once all are done)."""
        order = self._order or []
        if not order:
            return self.start_seq
        return order[min(self._k, len(order) - 1)].seq

    @property
    def idle(self) -> bool:
        """Motors idle: on the ground running the items after a mission's NAV_LAND."""
        return self._ground and self.mode is Mode.MISSION

    def _build_order(self) -> list[MissionStep]:
        steps = self._mission
        index = {st.seq: i for i, st in enumerate(steps)}
        jumps = [Jump(index.get(st.target, -1), int(st.value)) if st.kind == "jump" else None
                 for st in steps]  # fmt: skip
        try:
            order = flight_order(jumps, index.get(self.start_seq, 0))
        except OrderError:  # refused at upload; a hand-made mission is flown once through
            order = [i for i, st in enumerate(steps) if st.kind != "jump"]
        return [steps[i] for i in order]

    def _rtl_point(self, x: np.ndarray) -> np.ndarray:
        """The nearest (horizontally) of home and the rally points, at altitude x[2]."""
        spots = [self.home, *self.rally]
        best = min(spots, key=lambda p: math.hypot(p[0] - x[0], p[1] - x[1]))
        return np.array([best[0], best[1], x[2]])

    # -- requests ------------------------------------------------------------
    def request(self, req: Request, t: float, state: State | None) -> str | None:
        """Carry out ``req`` at time ``t``; None if done, else why not."""
        new = next_mode(self.mode, req)
        if new is None:
            return f"{req.value} is not possible in {self.mode.value}"
        if state is None:
            return "no state estimate yet"
        if new is Mode.MISSION and not any(s.point is not None for s in self._mission):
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
        self._mission_land = False
        if mode is Mode.MISSION:
            fresh = self._order is None or self.mission_finished
            if fresh and self.mission_finished:
                self.start_seq = 0  # flown to its end: a new start begins again (PX4)
            order = self._build_order() if fresh else self._order
            k = 0 if fresh else self._k
            kept = (self._order, self._k)
            self._order, self._k = order, k
            try:
                plan = self._mission_plan(x, from_k=k)  # first: it may raise
            except PlanError:
                self._order, self._k = kept
                raise
            self.mode, self._t0, self._plan = mode, t, plan
            self._land.reset()
            self.mission_started, self.mission_finished, self._ground = True, False, False
            if order and k < len(order):
                self._current = order[k].seq
            return
        self.mode, self._t0, self._targets, self._after_mission = mode, t, [], None
        self._ground = False
        self._land.reset()
        if mode is not Mode.LAND:
            self._land_k = None
        if mode is Mode.TAKEOFF:
            self._plan = PointToPoint(x, np.array([x[0], x[1], -self.takeoff_alt_m]), CLIMB_M_S)
        elif mode is Mode.HOLD:
            self._plan = Hold(x)  # a hard stop: a geofence breach holds nearest the fence
        elif mode is Mode.LAND:
            self._plan = self._braked(x, state, lambda p: Descent(p, self.descent, self.ts_s))
        elif mode is Mode.RTL:
            self._plan = self._braked(
                x, state, lambda p: PointToPoint(p, self._rtl_point(p), self.speed)
            )
        elif mode is Mode.OFFBOARD:
            # the fastest a DO_CHANGE_SPEED may ask; the lateral acceleration the thrust allows
            self._plan = OffboardPlan(self.setpoints, x, state.euler()[2], t, MAX_SPEED_M_S,
                                      2.0 * self.max_accel)  # fmt: skip
        elif mode is Mode.STANDBY:
            self._plan = None

    def _braked(self, x: np.ndarray, state: State, then: Callable[[np.ndarray], Plan]) -> Braked:
        """``then``'s plan, made from where the vehicle comes to rest from its velocity
        (:mod:`autopilot.flight.brake`)."""
        return Braked(x, np.array(state.v, dtype=float), then, self.brake, self.ts_s)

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
        self._after_mission = None
        self._land.reset()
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
                    from_k=self._targets[0].k,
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
        from_k: int = 0,
        speed: float | None = None,
        start: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> MissionPlan:
        """The plan from ``x`` through the flight order from index ``from_k`` on (a
        replan starts at ``speed`` with the ``start`` velocity and acceptance);
        sets the targets, what follows the mission and the notes only once it exists
        (PlanError leaves them as they were)."""
        order = self._order or []
        points = [x]
        speeds: list[float] = []
        holds = [0.0]
        owners = [-1]  # the order index of each point (-1: not an item)
        radii = [0.0]
        timed: list[tuple[int, int, float]] = []  # (order index, point index, time on it)
        after: Request | None = None
        land_k: int | None = None
        speed = self.speed if speed is None else speed
        on_ground = x[2] > -0.3 and start is None
        first = next((st for st in order[from_k:] if st.point is not None), None)
        if on_ground and first is not None and first.kind != "takeoff":
            # climb straight up to the first item's altitude before heading there
            points.append(np.array([x[0], x[1], float(first.point[2])]))  # type: ignore[index]
            speeds.append(CLIMB_M_S)
            holds.append(0.0)
            owners.append(-1)
            radii.append(0.0)
        for k in range(from_k, len(order)):
            step = order[k]
            if step.kind == "speed":
                speed = step.value
            if step.kind in INSTANT_KINDS:
                timed.append((k, len(points) - 1, holds[-1]))
                continue
            if step.kind == "delay":
                holds[-1] += step.value
                timed.append((k, len(points) - 1, holds[-1]))
                continue
            if step.kind == "rtl":
                after = Request.RTL
                timed.append((k, len(points) - 1, holds[-1]))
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
            owners.append(-1 if step.kind == "land" else k)  # LAND: reached at touchdown
            radii.append(step.accept_m if step.accept_m > 0.0 else DEFAULT_ACCEPT_M)
            if step.kind == "land":
                after, land_k = Request.LAND, k
                break
        if len(points) == 1:  # nothing to fly to (a delay or instant items only): stay
            points.append(x.copy())
            speeds.append(speed)
            holds.append(0.0)
            owners.append(-1)
            radii.append(0.0)
        v0, a0 = start if start is not None else (None, None)
        plan = plan_mission(points, speeds, self.max_accel, holds, v0, a0, self.max_jerk)
        self._after_mission, self._land_k = after, land_k
        targets = [
            _Target(float(tm), order[k].seq, np.asarray(pt, float), r, k)
            for tm, k, pt, r in zip(plan.times, owners, points, radii, strict=True)
            if k >= 0
        ]
        for k, i, offset in timed:
            t_due = float(plan.times[i]) + offset
            targets.append(_Target(t_due, order[k].seq, np.asarray(points[i], float), math.inf, k))
        self._targets = sorted(targets, key=lambda tg: tg.k)
        for run in plan.slowed():
            # leg i ends at point i + 1: name the items by their seq
            lo_k, hi_k = owners[plan.kept[run.first + 1]], owners[plan.kept[run.last + 1]]
            lo = order[lo_k].seq if lo_k >= 0 else -1
            hi = order[hi_k].seq if hi_k >= 0 else lo
            items = f"item {hi}" if lo == hi else f"items {lo}-{hi}"
            self._notes.append(  # within one 50-character STATUSTEXT
                f"{items} slowed x{run.factor:.2f} "
                f"(asked {run.asked_m_s2:.0f} m/s2 {run.asked_m_s3:.0f} m/s3)"
            )
        return plan

    def _reach(self, target: _Target, rep: StepReport) -> None:
        rep.reached.append(target.seq)
        self._k = target.k + 1
        order = self._order or []
        if self._k < len(order):
            rep.current = order[self._k].seq

    def _check_targets(self, tr: float, state: State, rep: StepReport) -> None:
        """Items whose time has come are reached once the vehicle is within their
        acceptance radius; one still outside it when the next item's time (or the
        plan's end) comes is reported missed, with how close it came."""
        x = np.asarray(state.x, dtype=float)
        while self._targets and tr >= self._targets[0].t - 1e-9:
            target = self._targets[0]
            miss = float(np.linalg.norm(x - target.point))
            if miss <= target.radius_m:
                self._reach(self._targets.pop(0), rep)
                continue
            due = self._targets[1].t if len(self._targets) > 1 else self._plan_end()
            if tr < due:
                break
            self._targets.pop(0)
            self._k = target.k + 1
            rep.notes.append(
                f"item {target.seq} missed: {miss:.1f} m away, "
                f"acceptance radius {target.radius_m:g} m"
            )

    def _finish(self, rep: StepReport) -> None:
        if self.mission_started and not self.mission_finished:
            self.mission_finished = rep.finished = True

    def _touchdown(self, t: float, rep: StepReport) -> bool:
        """A mission's NAV_LAND has touched down: report it, then run the items after it
        on the ground (True), or end the mission (False: the vehicle is landed)."""
        order, k = self._order or [], self._land_k
        self._land_k = None
        assert k is not None
        self._reach(_Target(0.0, order[k].seq, np.zeros(3), 0.0, k), rep)
        ground: list[_Target] = []
        wait = 0.0
        for j in range(k + 1, len(order)):
            step = order[j]
            if step.point is not None or step.kind == "rtl":
                break  # the mission ends on the ground: no flight after a landing here
            wait += step.value if step.kind == "delay" else 0.0
            ground.append(_Target(wait, step.seq, np.zeros(3), math.inf, j))
        if not ground:
            self._finish(rep)
            return False
        self.mode, self._t0, self._plan, self._targets = Mode.MISSION, t, None, ground
        self._ground = True
        return True

    def _plan_end(self) -> float:
        return self._plan.duration_s if self._plan is not None else 0.0

    # -- each step -------------------------------------------------------------
    def reference(self, t: float, state: State) -> tuple[Reference, StepReport]:
        rep = StepReport(notes=self._notes)
        self._notes = []
        if self._current is not None:
            rep.current, self._current = self._current, None
        if self.idle:
            self._ground_step(t, state, rep)
            return Reference.of(np.array(state.x)), rep
        plan = self._plan
        if plan is None:
            return Reference.of(np.array(state.x)), rep
        if isinstance(plan, OffboardPlan):
            return plan.reference(t, state), rep
        tr = t - self._t0
        self._check_targets(tr, state, rep)
        if self.mode is Mode.LAND:
            if self._land.update(t, -float(state.x[2]), float(state.v[2]), state.w,
                                 self.thrust_share):  # fmt: skip
                if self._mission_land and self._touchdown(t, rep):
                    rep.mode_changed = Mode.MISSION
                    return Reference.of(np.array(state.x)), rep
                self.mode, self._plan = Mode.STANDBY, None
                rep.mode_changed, rep.landed = Mode.STANDBY, True
                return Reference.of(np.array(state.x)), rep
        elif tr > plan.duration_s and self.mode in (Mode.TAKEOFF, Mode.MISSION, Mode.RTL):
            from_mission = self.mode is Mode.MISSION
            follow = self._after_mission if from_mission else None
            new = next_mode(self.mode, follow or Request.DONE)
            if new is not None:
                if from_mission and follow is not Request.LAND:
                    self._finish(rep)  # flown out, or handed over to the return (PX4)
                self._enter(new, t, state)
                self._mission_land = from_mission and follow is Request.LAND
                rep.mode_changed = new
                plan = self._plan
                tr = 0.0
        if plan is None:
            return Reference.of(np.array(state.x)), rep
        if isinstance(plan, OffboardPlan):  # entered just now (no mode does that yet)
            return plan.reference(t, state), rep
        return plan.at(tr), rep

    def _ground_step(self, t: float, state: State, rep: StepReport) -> None:
        """On the ground after a mission's NAV_LAND: the items after it, by time; then
        landed (the caller disarms)."""
        self._check_targets(t - self._t0, state, rep)
        if self._targets:
            return
        if rep.reached:  # the last item: the caller carries it out (it may disarm) first
            self._finish(rep)
            return
        self.mode, self._ground = Mode.STANDBY, False
        rep.mode_changed, rep.landed = Mode.STANDBY, True
