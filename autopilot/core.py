"""The autopilot core: estimator, arming and the flight controller on a reference.

One class, no I/O and no clock of its own: it is driven by sensor samples
(their time stamps are the autopilot's clock) and answers each with rotor
thrusts. The SITL process (``autopilot serve``) wraps it in MAVLink; the
in-process harness (``sim run``) calls it directly, so both fly the same code.

Sequence: the estimator aligns on the first ``align_s`` seconds of data; with
``auto_arm`` the autopilot arms on the step the estimator is aligned, and the
reference clock starts at that step (t = 0 of the flight). After the
reference ends it holds its last point with the geometric law and no more
supervision (the jump from the reference's last velocity to a hold is not a
manoeuvre to switch on).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.control.types import Reference, State, reference_of
from autopilot.controller import FlightController, StepResult
from autopilot.cputime import charge, new_meter, now_ns, rewind
from autopilot.estimation.ekf import (
    A_BARO,
    AIDING_RECORD,
    BARO,
    clear_aiding_record,
    finite_sum,
    fuse_booked,
)
from autopilot.estimation.estimator import Estimator, Measurement, gps_timeout, rotvec_between
from autopilot.flight.brake import BrakeLimits
from autopilot.flight.descent import DescentSpeeds
from autopilot.flight.manager import FlightManager, StepReport
from autopilot.flight.modes import MODE_OF_REQUEST, Mode, Request
from autopilot.flight.offboard import SetpointStream
from autopilot.flight.offboard_index import SetpointIndex
from autopilot.supervisor import Law, Variant
from mavcontract.presets import NOISE_PRESETS, Preset, SensorParams
from mavcontract.trajectory import Trajectory

__all__ = [
    "REF_DONE",
    "REF_GRID",
    "REF_HOLD",
    "Actuation",
    "Autopilot",
    "reference_step",
    "warm_up",
]

#: :func:`reference_step`'s answer beside k: the grid's sample k, the reference's end
#: held (k past its duration), or the reference complete (its end held by the
#: geometric law, no switching)
REF_GRID, REF_HOLD, REF_DONE = 0, 1, 2


@njit(cache=True)
def reference_step(
    t: float, t_arm: float, ts: float, n_steps: int, k_end: int
) -> tuple[int, int]:  # pragma: no cover - compiled
    """The reference step k of sensor time ``t`` [s] for a flight armed at ``t_arm`` [s]
    with step ``ts`` [s], ``n_steps`` steps of reference whose grid holds the samples
    below ``k_end``; and which reference that step flies (REF_GRID, REF_HOLD, REF_DONE).
    :meth:`Autopilot.fly`'s (and the compiled flight stretch's, ``sim.stretch``)."""
    k = int(np.rint((t - t_arm) / ts))
    return k, which_reference(k, n_steps, k_end)


@njit(cache=True)
def which_reference(k: int, n_steps: int, k_end: int) -> int:  # pragma: no cover - compiled
    """Which reference step ``k`` flies (:func:`reference_step`)."""
    if k >= n_steps:
        return REF_DONE
    return REF_GRID if k < k_end else REF_HOLD


#: a NamedTuple built without its Python-level ``__new__`` (the same tuple, cheaper)
_new = tuple.__new__


class Actuation(NamedTuple):
    """The answer to one sensor step: armed flag and rotor thrusts [N] (4,)."""

    armed: bool
    rotor_thrusts_n: np.ndarray
    step: StepResult | None  # the controller's step, if it ran


class Autopilot:
    """Estimator + flight controller flying one reference.

    Parameters
    ----------
    preset : Preset
    variant : Variant
    trajectory : Trajectory
        The reference to fly once armed.
    sensors : SensorParams
        The noise figures the EKF assumes.
    auto_arm : bool
        Arm as soon as the estimator is aligned (tests, scripted flights).
    duration_s : float, optional
        How long to fly the reference (default its own duration; past its end
        the reference holds its last point).
    supervisor_offsets : ndarray (n, 3), optional
        NED position errors [m] added, step by step, to the reference the
        supervisor measures (not the one the laws track): the trajectory
        measurement noise of the paper's Table 9 scenario.
    custom : mapping Law -> str, optional
        Sides flown by a user's law (see :class:`FlightController`).
    lookahead_s : float
        The supervisor measures the named reference this far ahead [s] (a
        look-ahead variant of the proactive layer: P of where the path will be;
        Psi still of the present state). 0: the paper's rule.
    """

    def __init__(
        self,
        preset: Preset,
        variant: Variant,
        trajectory: Trajectory | None,
        sensors: SensorParams,
        auto_arm: bool = True,
        duration_s: float | None = None,
        supervisor_offsets: np.ndarray | None = None,
        custom: Mapping[Law, str] | None = None,
        lookahead_s: float = 0.0,
    ) -> None:
        self.preset = preset
        self.supervisor_offsets = supervisor_offsets
        self.ts = preset.sim.ts_s
        self.lookahead_steps = int(round(lookahead_s / self.ts))
        #: the supervisor measures the reference the laws track (no noise, no look-ahead)
        self._exact = supervisor_offsets is None and not self.lookahead_steps
        self.trajectory = trajectory
        #: with no named reference, flight modes (takeoff, mission, land...) decide what to fly
        self.manager: FlightManager | None = None
        self.n_steps = self._k_end = 0
        self._ref_duration = 0.0
        if trajectory is None:
            veh = preset.vehicle
            lateral = math.sqrt(
                max(veh.max_total_thrust_n**2 / veh.mass_kg**2 - veh.gravity_m_s2**2, 1.0)
            )
            # a mission's reference asks at most half the lateral acceleration the
            # thrust allows, and at most twice the jerk j_lim (Table 5) that P's jerk
            # term is scaled by: where legs join P then stays well under P_th (T2 and
            # T4 missions: P <= 0.5), while the printed T1/T3 turn still crosses it
            mis = preset.mission
            stream = SetpointStream(
                SetpointIndex(preset.supervisor, self.ts, veh.gravity_m_s2),
                preset.safety.offboard_loss_s,
            )
            self.manager = FlightManager(mis.takeoff_alt_m, mis.speed_m_s, 0.5 * lateral,
                                         2.0 * preset.supervisor.jerk_limit_m_s3,
                                         stream, DescentSpeeds.of(mis), self.ts,
                                         BrakeLimits.of(mis))  # fmt: skip
        else:
            self._ref_duration = trajectory.duration_s
            seconds = trajectory.duration_s if duration_s is None else duration_s
            self.n_steps = max(1, int(round(seconds / self.ts)))
            times = np.arange(self.n_steps) * self.ts  # k Ts, as float(k) * Ts
            self.grid = trajectory.grid(times)
            self._hold = Reference.of(trajectory.sample(trajectory.duration_s).x)
            # reference(k) is the grid's sample for k below this (k Ts within the duration)
            past = np.flatnonzero(times > self._ref_duration)
            self._k_end = int(past[0]) if past.size else self.n_steps
        self.report: StepReport | None = None
        #: the reference of the last controller step (logs), whichever mode made it
        self.last_reference: Reference | None = None
        self.estimator = Estimator(sensors, preset.estimator, preset.vehicle.gravity_m_s2)
        self.controller = FlightController(preset, variant, custom)
        self.auto_arm = auto_arm
        self.armed = False
        self.t_arm: float | None = None
        #: NAV_TAKEOFF asked on the ground before arming: flown on the arm (as PX4 does)
        self.takeoff_on_arm = False
        self.estimate: State | None = None
        self._zero = np.zeros(4)
        self._last_k = -1

    # -- arming -------------------------------------------------------------
    def arm(self, t: float, require_aligned: bool = True) -> bool:
        """Arm at sensor time ``t`` [s] if the estimator is aligned (or if not
        ``require_aligned``: truth-fed studies); the flight starts now."""
        if self.armed or (require_aligned and not self.estimator.aligned):
            return self.armed
        self.armed, self.t_arm = True, t
        self.controller.reset(0.0)
        if self.manager is not None:
            # PX4 arms into OFFBOARD if it was asked for disarmed and the stream is alive
            offboard = self.manager.mode is Mode.OFFBOARD
            if not (offboard and self.manager.setpoints.unavailable(t) is None):
                self.manager.mode = Mode.STANDBY
            if self.takeoff_on_arm:
                self.takeoff_on_arm = False
                self.request(Request.TAKEOFF, t)
        return True

    def disarm(self) -> None:
        self.armed = False
        self.takeoff_on_arm = False
        if self.manager is not None:
            self.manager.mode = Mode.STANDBY

    @property
    def mode(self) -> Mode:
        """The flight mode (a named reference flies as REFERENCE)."""
        if self.manager is not None:
            return Mode.TAKEOFF if self.takeoff_on_arm else self.manager.mode
        return Mode.REFERENCE if self.armed else Mode.STANDBY

    def request(self, req: Request, t: float) -> str | None:
        """A mode change asked by a ground station; None if done, else why not."""
        if self.manager is None:
            return "flying a named reference (started with --fly)"
        if not self.armed and req is Request.TAKEOFF:
            # PX4: the takeoff mode may be chosen on the ground; it flies once armed
            if self.estimate is None:
                return "no state estimate yet"
            self.takeoff_on_arm = True
            self.manager.mode = Mode.STANDBY  # the latest choice wins (not OFFBOARD)
            return None
        if not self.armed and req is not Request.OFFBOARD:  # OFFBOARD: PX4 takes it disarmed
            return "not armed"
        if self.manager.mode is MODE_OF_REQUEST.get(req):
            return None  # already flying it: a retried or duplicated command changes nothing
        reason = self.manager.request(req, t, self.estimate)
        if reason is None:
            self.controller.supervisor.proactive.reset()  # a new reference, not a manoeuvre
            self.takeoff_on_arm = False  # (OFFBOARD chosen disarmed: the latest choice wins)
        return reason

    def change_speed(self, speed_m_s: float, t: float) -> str | None:
        """DO_CHANGE_SPEED from a ground station; None if done, else why not."""
        if self.manager is None:
            return "flying a named reference (started with --fly)"
        return self.manager.change_speed(speed_m_s, t)

    def _fly_modes(self, t: float, state: State) -> Actuation:
        assert self.manager is not None and self.t_arm is not None
        ref, self.report = self.manager.reference(t, state)
        if self.report.mode_changed is not None:
            # a new mode flies a new reference: its jump from the old one is no manoeuvre
            self.controller.supervisor.proactive.reset()
        if self.report.landed:
            self.disarm()
            return Actuation(False, self._zero, None)
        if self.manager.mode is Mode.STANDBY or self.manager.idle:  # armed on the ground: idle
            return Actuation(True, self._zero, None)
        self.last_reference = ref
        # OFFBOARD: P from the setpoints' own history (autopilot.flight.offboard_index)
        index = self.manager.setpoints.index if self.manager.mode is Mode.OFFBOARD else None
        p = index.step(t) if index is not None else None
        res = self.controller.step(t - self.t_arm, state, ref, p=p)
        # the land detector's low-thrust test reads it next step
        veh = self.preset.vehicle
        self.manager.thrust_share = float(res.rotor_thrusts_n.sum()) / (
            veh.mass_kg * veh.gravity_m_s2
        )
        return Actuation(True, res.rotor_thrusts_n, res)

    def apply(self, preset: Preset, variant: Variant) -> None:
        """New gains, thresholds or rule (from the parameter protocol), next step on."""
        self.preset = preset
        self.controller.retune(preset, variant)
        if self.manager is not None:
            self.manager.takeoff_alt_m = preset.mission.takeoff_alt_m
            self.manager.descent = DescentSpeeds.of(preset.mission)
            self.manager.brake = BrakeLimits.of(preset.mission)
            self.manager.setpoints.loss_s = preset.safety.offboard_loss_s
            index = self.manager.setpoints.index
            if index is not None and index.prm != preset.supervisor:
                g = preset.vehicle.gravity_m_s2
                self.manager.setpoints.index = SetpointIndex(preset.supervisor, self.ts, g)

    # -- the step ------------------------------------------------------------
    def flight_step(self, t: float) -> int:
        """Index of the reference sample for sensor time ``t`` (-1 before arming)."""
        if self.t_arm is None:
            return -1
        k: int = reference_step(t, self.t_arm, self.ts, self.n_steps, self._k_end)[0]
        return k

    @property
    def flight_done(self) -> bool:
        """The named reference has been flown to its end."""
        return self.manager is None and self.t_arm is not None and self._last_k >= self.n_steps - 1

    def reference(self, k: int) -> Reference:
        """The reference of step ``k`` (its last point held past its end)."""
        grid = which_reference(k, self.n_steps, self._k_end) == REF_GRID
        return reference_of(self.grid.vectors[k]) if grid else self._hold

    def _measured(self, k: int, ref: Reference) -> Reference | None:
        """The reference as the supervisor measures it at step ``k`` (None: exact)."""
        offsets = self.supervisor_offsets
        if self.lookahead_steps:
            ref = self.reference(k + self.lookahead_steps)
            if offsets is None or k >= len(offsets):
                return ref
        if offsets is None or k >= len(offsets):
            return None
        vector = ref.vector.copy()
        vector[0:3] += offsets[k]
        return Reference(vector)

    def on_sensors(self, t: float, measurements: list[Measurement]) -> Actuation:
        """Take this step's measurements at sensor time ``t`` [s]; return the actuation."""
        return self.fly(t, self.ingest(t, measurements))

    def ingest(self, t: float, measurements: list[Measurement]) -> State | None:
        """Feed the estimator this step's measurements; arm if due. Returns the estimate."""
        est = self.estimator
        self.estimate = est.step(t, measurements)  # est.push_all(measurements), est.step(t)
        if self.auto_arm and not self.armed and self.estimate is not None:
            self.arm(t)
        return self.estimate

    @property
    def last_step(self) -> int:
        """The reference step k of the last :meth:`fly` that ran the controller."""
        return self._last_k

    @property
    def exact_reference(self) -> bool:
        """The supervisor measures the reference the laws track (no offsets, no look-ahead)."""
        return self._exact

    def hand_over(self) -> tuple[float, int, int, np.ndarray]:
        """What a compiled caller (``sim.stretch``) needs to run :meth:`fly`'s named-
        reference case itself (:func:`reference_step`): the arming time [s] (armed), the
        reference's steps, the grid's end (k_end) and its rows (the array: read only)."""
        assert self.t_arm is not None
        return self.t_arm, self.n_steps, self._k_end, self.grid.vectors

    def take_back(self, k: int, estimate: State | None) -> None:
        """Book steps a compiled caller flew as :meth:`fly` would, the last one reference
        step ``k`` on the grid, and the estimator's estimate now."""
        self._last_k = k
        self.last_reference = reference_of(self.grid.vectors[k])
        if estimate is not None:
            self.estimate = estimate

    def ingest_imu(self, t: float, t_imu: float, z: np.ndarray) -> State | None:
        """:meth:`ingest` of a step whose one measurement is an IMU sample ``z``
        (f_m(3) m/s^2, w_m(3) rad/s, FRD) taken at ``t_imu`` [s] (most steps)."""
        self.estimate = self.estimator.step_imu(t, t_imu, z)
        if self.auto_arm and not self.armed and self.estimate is not None:
            self.arm(t)
        return self.estimate

    def fly(self, t: float, state: State | None) -> Actuation:
        """Run the controller on ``state`` (estimate, or truth in truth-fed studies)."""
        if not self.armed or state is None:
            return Actuation(self.armed, self._zero, None)
        if self.manager is not None:
            return self._fly_modes(t, state)
        # self.flight_step(t) and which reference (armed, so t_arm is set)
        k, which = reference_step(t, self.t_arm, self.ts, self.n_steps, self._k_end)  # type: ignore[arg-type]
        self._last_k = k
        if which == REF_DONE:  # reference complete: hold its end, no more switching
            self.last_reference = self._hold
            res = self.controller.step_fixed(k * self.ts, state, self._hold, Law.GEOMETRIC)
        else:
            # self.reference(k), inlined
            ref = reference_of(self.grid.vectors[k]) if which == REF_GRID else self._hold
            self.last_reference = ref
            measured = None if self._exact else self._measured(k, ref)
            res = self.controller.step(k * self.ts, state, ref, measured)
        return _new(Actuation, (True, res.rotor_thrusts_n, res))  # every step: no __new__


def warm_up(preset: Preset) -> None:
    """Load (or compile) every numba kernel once, so no flight step waits for the JIT."""
    state = State.of([0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.1])
    ref = Reference.of([0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.0])
    for variant in (Variant.EULER, Variant.GEOMETRIC):
        ctrl = FlightController(preset, variant)
        ctrl.step(0.0, state, ref)
        ctrl.step(0.01, state, ref)
    sens = NOISE_PRESETS["mems"]
    ekf = Estimator(sens, preset.estimator, preset.vehicle.gravity_m_s2).ekf
    ekf.initialize(state.x, state.v, state.q, np.zeros(3), np.zeros(3), np.ones(15))
    ekf.propagate(np.array([0.0, 0.0, -preset.vehicle.gravity_m_s2]), np.zeros(3), preset.sim.ts_s)
    imu = np.array([0.0, 0.0, -preset.vehicle.gravity_m_s2, 0.0, 0.0, 0.0])
    ekf.propagate_imu(imu, preset.sim.ts_s, np.zeros(3))
    ekf.propagate_imu_if_finite(imu, preset.sim.ts_s, np.zeros(3), np.empty(13))  # Estimator.step's
    ekf.propagate_imu_if_finite(imu, 2.0 * preset.sim.ts_s, np.zeros(3), np.empty(13))  # a new dt
    reference_step(0.0, 0.0, preset.sim.ts_s, 1, 1)  # Autopilot.fly's
    ekf.update_gps(np.concatenate([state.x, state.v]))
    ekf.update_baro(5.0)
    ekf.update_mag(np.asarray(sens.mag_field_ned))
    # the EKF's kernels that only compiled code (sim.stretch) calls in flight: a caller
    # compiled from a cold cache would otherwise add their signatures mid-flight
    aid = ekf.aiding_hand_over()
    rec = np.empty(AIDING_RECORD)
    clear_aiding_record(rec)
    fuse_booked(ekf.meter, BARO, ekf.P, aid.x, ekf.nominal, aid.h_baro, aid.r_baro,
                np.array([5.0]), aid.no_hx, aid.gate_1, aid.baro_s, aid.baro_si, aid.baro_k,
                aid.baro_y, rec, A_BARO)  # fmt: skip
    finite_sum(imu)
    gps_timeout(math.nan, 0.0, False, 1.0)
    ekf.reset_to_gps(np.concatenate([state.x, state.v]))  # gps_reset
    rotvec_between(state.q, state.q)  # the alignment's (quat_multiply, from Python)
    meter = new_meter()  # the CPU meters' kernels, called only from compiled code in flight
    charge(meter, now_ns(meter))
    rewind(meter, 0, 0)
