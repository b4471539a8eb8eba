"""In-process flight: vehicle, sensors, estimator and flight controller in one loop.

``fly(...)`` is a plain function that returns the histories, metrics and an
:class:`ExitStatus`; the CLI (``sim run``) and the benchmarks call it. No
sockets: this is the one place (with the reproduction campaigns) that puts the
autopilot's classes and the vehicle model in one process.

With ``estimator="ekf"`` (the default of ``sim run``) the laws and the
supervisor's Psi read the EKF's estimate; truth is used only for metrics.
Before the flight the filter aligns on a straight, level run-in at the
reference's start velocity (``EstimatorParams.align_s``), so the flight starts
on the reference exactly as a truth-fed flight does.
"""

from __future__ import annotations

import enum
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from autopilot.control.custom import LawChoice
from autopilot.control.types import State
from autopilot.core import Actuation, Autopilot, warm_up
from autopilot.cputime import M_NS
from autopilot.estimation.estimator import Estimator, Kind, Measurement
from autopilot.supervisor import Event, Law, Variant
from mavcontract.hil import rotor_thrusts_from_controls
from mavcontract.presets import NOISE_PRESETS, Home, Preset, SensorParams
from mavcontract.trajectory import Trajectory, make_trajectory
from sim import stretch
from sim.metrics import hover_power_w, rmse, rotor_power_w
from sim.sensors import Reading
from sim.start import release_state
from sim.stretch import END_CHECK, END_DONE, off_course, step_end
from sim.wind import Gust, wind_for
from sim.world import SimulatedVehicle

__all__ = ["ExitStatus", "FlightLog", "FlightResult", "fly"]

#: sim.stretch.step_end run as Python: its one definition, without a compiled call's
#: cost on every step of the loop
step_end_py = step_end.py_func


class ExitStatus(enum.Enum):
    """Why a flight ended."""

    COMPLETE = "completed"
    DIVERGED = "diverged: tracking error over the limit"
    NONFINITE = "state became non-finite"
    NOT_ARMED = "never armed: the estimator did not align"


@dataclass
class FlightLog:
    """Per-step histories (N samples, times t_k = k Ts), world NED."""

    t: np.ndarray
    state: np.ndarray  # (N, 13) truth
    x_ref: np.ndarray  # (N, 3)
    rotor_n: np.ndarray  # (N, 4) applied rotor thrusts
    law: np.ndarray  # 0 euler, 1 geometric
    p: np.ndarray
    psi: np.ndarray
    estimate: np.ndarray | None = None  # (N, 13) what the laws flew on (EKF)
    nees: np.ndarray | None = None  # (N,) position+velocity NEES (if recorded)

    @property
    def x(self) -> np.ndarray:
        """True positions (N, 3)."""
        return self.state[:, 0:3]


@dataclass
class FlightResult:
    """Outcome and metrics of one flight."""

    trajectory: str
    law: str
    preset: str
    seed: int
    estimator: str
    noise: str
    exit_status: ExitStatus
    duration_s: float
    rmse_m: float
    energy_kj: float
    hover_floor_kj: float
    cpu_ms: float
    cpu_us_per_step: float
    est_cpu_ms: float
    max_thrust_n: float
    wall_s: float
    events: list[Event]
    log: FlightLog = field(repr=False)
    est_pos_rmse_m: float = math.nan
    est_vel_rmse_m_s: float = math.nan
    est_att_rmse_deg: float = math.nan
    rejected: dict[str, int] = field(default_factory=dict)

    @property
    def switches(self) -> int:
        """Law changes in either direction."""
        return sum(e.kind in ("switch", "switch_back") for e in self.events)

    @property
    def law_fault(self) -> Event | None:
        """The custom law's fault (the built-in Euler law flew on from there), if any."""
        return next((e for e in self.events if e.kind == "law_fault"), None)

    @property
    def realtime_factor(self) -> float:
        """Simulated seconds per wall-clock second of the flight loop."""
        return self.duration_s / self.wall_s if self.wall_s > 0 else math.inf

    def summary(self) -> dict[str, object]:
        """The JSON-ready record of this flight (no histories)."""
        out: dict[str, object] = {
            "trajectory": self.trajectory,
            "law": self.law,
            "preset": self.preset,
            "seed": self.seed,
            "estimator": self.estimator,
            "noise": self.noise,
            "exit_status": self.exit_status.name.lower(),
            "duration_s": round(self.duration_s, 6),
            "rmse_m": self.rmse_m,
            "energy_kj": self.energy_kj,
            "hover_floor_kj": self.hover_floor_kj,
            "cpu_ms": self.cpu_ms,
            "cpu_us_per_step": self.cpu_us_per_step,
            "est_cpu_ms": self.est_cpu_ms,
            "switches": self.switches,
            "law_fault": None if self.law_fault is None else self.law_fault.as_dict(),
            "events": [e.as_dict() for e in self.events],
            "max_thrust_n": self.max_thrust_n,
            "wall_s": self.wall_s,
            "realtime_factor": self.realtime_factor,
        }
        if self.estimator == "ekf":
            out.update(
                est_pos_rmse_m=self.est_pos_rmse_m,
                est_vel_rmse_m_s=self.est_vel_rmse_m_s,
                est_att_rmse_deg=self.est_att_rmse_deg,
                rejected=self.rejected,
            )
        return out


def initial_state(
    traj: Trajectory, preset: Preset, rng: np.random.Generator, at_rest: bool = False
) -> np.ndarray:
    """On the reference at t = 0 with its velocity (``at_rest``: at rest there, hovering),
    level, plus the preset's seeded offsets."""
    s = release_state(traj, preset.offsets, rng)
    if at_rest:
        s[3:6] = 0.0
    return s


class _Wire:
    """Both ends of the HIL link in one process: messages packed and decoded, no sockets.

    The autopilot end is the node ``autopilot serve`` runs (:mod:`autopilot.node`),
    with no ground station and the sim clock as its wall clock.
    """

    def __init__(self, ap: Autopilot, world: SimulatedVehicle, preset: Preset,
                 variant: Variant) -> None:  # fmt: skip
        from autopilot.node import COMPONENT_ID as AP_COMPONENT
        from autopilot.node import AutopilotNode, AutopilotOptions
        from mavcontract.udp import mavlink
        from sim.hil import COMPONENT_ID as SIM_COMPONENT

        self.world, self.home = world, Home()
        self.sim_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=SIM_COMPONENT)
        self.ap_mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=AP_COMPONENT)
        self.rx = mavlink.MAVLink(None)
        opts = AutopilotOptions(preset, variant, None, gcs=[], home=self.home)
        self.node = AutopilotNode(opts, echo=lambda _text: None, autopilot=ap)
        self.step_us = int(round(preset.sim.ts_s * 1e6))
        self.f_max = preset.vehicle.rotor_max_thrust_n
        self.ap = ap

    def _over_the_wire(self, msg: Any, mav: Any) -> Any:
        return self.rx.decode(bytearray(msg.pack(mav)))

    def step(
        self, j: int, t: float, truth: np.ndarray
    ) -> tuple[Actuation, np.ndarray, State | None]:
        from sim.hil import sensor_messages

        t_us = j * self.step_us
        reply = None
        node = self.node
        for m in sensor_messages(self.world.sense(t), truth, t_us, self.home):
            for dest, out in node.on_sim(self._over_the_wire(m, self.sim_mav), t):
                if dest == "sim" and out.get_type() == "HIL_ACTUATOR_CONTROLS":
                    reply = out
        node.tick(t)  # the step's follow-up (failsafes, telemetry), as the runner does
        act = node.act
        assert reply is not None and act is not None
        r = self._over_the_wire(reply, self.ap_mav)
        rotors = rotor_thrusts_from_controls(r.controls, self.f_max)
        return act._replace(armed=bool(r.mode & 128)), rotors, self.ap.estimate


_KINDS = {k.value: k for k in Kind}
_NO_ESTIMATE = np.full(13, np.nan)
_RUN_IN = np.empty(0)  # fly()'s truth on a run-in step until something reads it


class _Logs:
    """The per-step histories of :func:`fly` as lists, one entry per flown step."""

    def __init__(self, estimates: bool, nees: bool) -> None:
        self.lists: tuple[Any, ...] = (
            [], [], [], [], [], [], [] if estimates else None, [] if nees else None,
        )  # fmt: skip
        self.blocks = False  # some entries of the row logs are blocks of rows (sim.stretch)

    def resize(self, k: int) -> None:
        """Make step ``k`` the next entry: a step skipped gets the empty rows the
        preallocated arrays had (NaN states, zeros), a repeated one is overwritten."""
        gap = (np.full(13, np.nan), np.zeros(14), np.zeros(4), False, 0.0, 0.0, _NO_ESTIMATE,
               math.nan)  # fmt: skip
        for log, empty in zip(self.lists, gap, strict=True):
            if log is not None:
                del log[k:]
                log.extend([empty] * (k - len(log)))

    def flight_log(self, flown: int, ts: float) -> FlightLog:
        """The histories of the first ``flown`` steps as arrays."""
        # (the stretch kernel appends blocks of rows, so those row logs are taken
        # whole: they hold exactly the flown steps' rows)
        cut = None if self.blocks else flown
        states, refs, rotors, laws, ps, psis, ests, nees = (
            None if log is None else log[:cut] if i in (0, 1, 2, 6) else log[:flown]
            for i, log in enumerate(self.lists)
        )
        return FlightLog(
            np.arange(flown) * ts, _rows(states, 13, flown), _rows(refs, 14, flown)[:, 0:3],
            _rows(rotors, 4, flown),
            np.array(laws, dtype=np.int8), np.array(ps, dtype=float), np.array(psis, dtype=float),
            None if ests is None else _rows(ests, 13, flown),
            None if nees is None else np.array(nees, dtype=float),
        )  # fmt: skip


def _rows(rows: list[np.ndarray] | None, width: int, count: int | None = None) -> np.ndarray:
    """(len(rows), width) array of equal-length float rows (also when there are none).

    The rows' bytes are joined (the flight's rows are C-contiguous float64 arrays:
    the bytes ``np.concatenate`` would copy), 3.5x cheaper than concatenate's checks
    of each array; a row that is not contiguous, or a total that does not add up,
    takes concatenate.
    """
    if not rows:
        return np.zeros((0, width))
    count = len(rows) if count is None else count  # (blocks of rows: ``count`` rows in all)
    try:
        data = bytearray(b"".join(rows))  # type: ignore[arg-type]
    except (BufferError, TypeError):  # a strided row: no contiguous bytes to join
        data = bytearray()
    if len(data) != count * width * 8:
        return np.concatenate([r.reshape(-1) for r in rows]).reshape(count, width)
    return np.frombuffer(data, dtype=np.float64).reshape(count, width)


def to_measurement(r: Reading) -> Measurement:
    """The autopilot's view of a simulated sensor reading."""
    return Measurement(_KINDS[r.kind], r.t, r.z, r.fix_type)


def fly(
    trajectory: str | Trajectory,
    variant: Variant | LawChoice,
    preset: Preset,
    seed: int = 0,
    wind: Gust | None = None,
    duration_s: float | None = None,
    estimator: str = "truth",
    noise: str = "mems",
    record_nees: bool = False,
    filter_noise: SensorParams | None = None,
    wire_codec: bool = False,
    sensors_hook: Callable[[float, list[Reading]], list[Reading]] | None = None,
    supervisor_offsets: np.ndarray | None = None,
    at_rest: bool = False,
    lookahead_s: float = 0.0,
) -> FlightResult:
    """Fly ``trajectory`` with the law ``variant`` under ``preset``.

    ``variant`` may be a :class:`LawChoice` (a user's law alone, or as a side of
    the switched pair); the result's ``law`` is then its label.

    ``wind`` defaults to the scenario's own (T3: the lateral gust); the flight
    lasts the trajectory's duration unless ``duration_s`` is given, and ends
    early if the state turns non-finite or the tracking error exceeds
    ``preset.sim.diverged_error_m``. ``estimator`` is ``"truth"`` or ``"ekf"``
    (with the ``noise`` preset of the sensors; the filter assumes the same
    figures unless ``filter_noise`` says otherwise); ``sensors_hook(t, readings)``
    may alter the readings (tests inject outliers and dropouts with it).
    ``supervisor_offsets`` (n, 3) [m] corrupt the reference the supervisor
    measures, step by step (Table 9's noise, see ``sim.reproduce.noise``).
    With ``wire_codec`` every sensor sample and actuator reply goes through the
    SITL's MAVLink messages (packed and decoded in process, no sockets): the
    same float32/degE7/cm quantisation and code path as ``sim serve`` +
    ``autopilot serve``, so a lockstep SITL flight reproduces it exactly.
    ``at_rest`` starts the vehicle hovering at the reference's first point
    instead of flying through it with the reference's velocity (the EKF then
    aligns at rest too). ``lookahead_s`` [s] makes the supervisor measure the
    reference that far ahead (the look-ahead variant; see :class:`Autopilot`).
    """
    if wire_codec and estimator != "ekf":
        raise ValueError("wire_codec needs estimator='ekf' (the SITL always flies on the EKF)")
    if estimator not in ("truth", "ekf"):
        raise ValueError(f"estimator must be 'truth' or 'ekf', not {estimator!r}")
    choice = variant if isinstance(variant, LawChoice) else LawChoice(variant)
    variant = choice.variant
    traj = make_trajectory(trajectory) if isinstance(trajectory, str) else trajectory
    if wind is None:
        wind = wind_for(traj.name)
    ts = preset.sim.ts_s
    n = int(round((duration_s if duration_s is not None else traj.duration_s) / ts))
    rng = np.random.default_rng(seed)

    warm_up(preset)
    start = initial_state(traj, preset, rng, at_rest)
    sens_prm = NOISE_PRESETS[noise] if estimator == "ekf" else None
    world = SimulatedVehicle(
        preset.vehicle, start, sens_prm, np.random.default_rng([seed, 1]),
        preset.estimator.align_s if sens_prm is not None else 0.0, wind,
    )  # fmt: skip
    assumed = filter_noise or sens_prm or NOISE_PRESETS[noise]
    ap = Autopilot(
        preset, variant, traj, assumed, auto_arm=True, duration_s=n * ts,
        supervisor_offsets=supervisor_offsets, custom=choice.custom, lookahead_s=lookahead_s,
    )  # fmt: skip
    est = ap.estimator if sens_prm is not None else None
    if est is None:
        ap.arm(0.0, require_aligned=False)

    # per flown step k = 0, 1, ... (appended in order: cheaper per step than writing
    # array rows; made arrays after the loop, inside the timed part)
    logs = _Logs(est is not None, record_nees and est is not None)
    state_log, ref_log, rotor_log, law_log, p_log, psi_log, est_log, nees_log = logs.lists
    substeps = preset.sim.substeps
    limit2 = preset.sim.diverged_error_m**2
    status = ExitStatus.COMPLETE
    geometric = Law.GEOMETRIC
    # CPU of the compiled controller and estimator work, on their meters (autopilot.cputime):
    # one definition whichever path runs a step (the stretch kernel calls the same timed calls)
    c_meter, e_meter = ap.controller.meter, ap.estimator.ekf.meter
    c_start, e_start = int(c_meter[M_NS]), int(e_meter[M_NS])
    flown = 0
    max_steps = n + int(math.ceil(4.0 * preset.estimator.align_s / ts)) + 10
    # to_measurement, inlined in the loop (tuple.__new__: without the NamedTuple's __new__)
    kinds, measurement, new = _KINDS, Measurement, tuple.__new__
    wall0 = time.perf_counter()
    wire = _Wire(ap, world, preset, variant) if wire_codec else None
    vehicle = world.vehicle
    # the methods the loop calls every step, looked up once
    sense, ingest, ap_fly, actuate = world.sense, ap.ingest, ap.fly, world.actuate
    ingest_imu = ap.ingest_imu
    # the vehicle's step and the next step's IMU sample in one call (most steps): the
    # readings of a hooked flight go through the hook, one at a time, instead
    imu_ahead = world.actuate_then_imu if est is not None and sensors_hook is None else None
    z_next: np.ndarray | None = None  # this step's IMU sample, taken by the last imu_ahead
    readings: list[Reading] = []
    pending: list[Reading] | None = None  # the next step's, made by the stretch kernel
    log_state, log_law, log_p, log_psi = (state_log.append, law_log.append, p_log.append,
                                          psi_log.append)  # fmt: skip
    log_rotors, log_ref = rotor_log.append, ref_log.append
    # runs of IMU-only steps in one compiled call (sim.stretch), where the flight allows
    st = None
    if (stretch.ENABLED and est is not None and wire is None and sensors_hook is None
            and nees_log is None and ap.manager is None and ap.exact_reference
            and ap.controller.hand_over() is not None):  # fmt: skip
        logs.blocks = True
        st = stretch.Stretcher(
            world,
            ap,
            substeps,
            max_steps,
            n,
            (state_log, ref_log, rotor_log, law_log, p_log, psi_log, est_log),
            limit2,
        )
    jn = 0  # the next step
    # where the kernel left the next step (sim.stretch: 1 its prediction made, 2 its
    # controller too, with its Actuation)
    carried: tuple[int, Actuation | None] = (0, None)
    while True:
        if jn >= max_steps:
            if not ap.armed:
                status = ExitStatus.NOT_ARMED
            break
        (resumed, act_k), carried = carried, (0, None)
        j = jn
        jn += 1
        t = j * ts
        # world.truth(t), inlined; no copy needed: each vehicle step makes a new state
        # array (sim.vehicle.Vehicle.step) and nothing writes into an old one
        if world.t_release is not None:
            truth = vehicle.state
        elif est is None or wire is not None:
            truth = world.carried_state(t)
        else:  # an EKF run-in step: only its log reads the carried state (made below)
            truth = _RUN_IN
        if wire is not None:
            act, rotors, flown_on = wire.step(j, t, truth)
            k = ap.flight_step(j * wire.step_us * 1e-6)
            world.actuate(t, act.armed, rotors, ts, substeps)
        elif est is not None and resumed:  # its prediction made by the stretch kernel
            flown_on = ap.estimate
        elif est is not None:
            if pending is not None:  # this step's readings, made by the stretch kernel
                readings, pending = pending, None
            elif z_next is None:
                readings = sense(t)
                if sensors_hook is not None and ap.armed:
                    readings = sensors_hook(t - (ap.t_arm or 0.0), readings)
            if z_next is not None:  # sense(t) was this IMU sample alone, taken ahead
                flown_on = ingest_imu(t, t, z_next)
            elif len(readings) == 1 and readings[0][0] == "imu":  # most other steps
                flown_on = ingest_imu(t, readings[0][1], readings[0][2])
            else:
                flown_on = ingest(t, [new(measurement, (kinds[r[0]], r[1], r[2], r[3]))
                                      for r in readings])  # fmt: skip
            if (st is not None and flown_on is not None and not st.off and ap.armed
                    and world.t_release is not None and not est.queued):  # fmt: skip
                # the kernel from this step's controller on, on the estimate just made
                m, left, z_next, act_k = st.run(j, flown_on.vector)
                if m:  # steps j .. j+m-1 flown, and logged: their ends, as below
                    k = st.k_last
                    flown = k + 1
                    ends = step_end(k, n)
                    if ends & END_CHECK:
                        truth = state_log[-1]
                        if truth.ndim == 2:  # a block of rows: its last
                            truth = truth[-1]
                        if off_course(truth, st.grid[k], limit2):
                            status = ExitStatus.DIVERGED
                            break
                    if ends & END_DONE:
                        break
                    jn, carried, pending = j + m, (left, act_k), st.pending
                    continue
        if wire is None:
            if est is None:
                flown_on = State(truth)
            if act_k is not None:  # its controller run by the stretch kernel
                act = act_k
            else:
                try:
                    act = ap_fly(t, flown_on)
                except ValueError:  # the state (or its estimate) is no longer finite
                    status = ExitStatus.NONFINITE
                    break
            k = ap.last_step if act.step is not None else -1  # ap.flight_step(t), as fly made it
            if imu_ahead is None:
                actuate(t, act.armed, act.rotor_thrusts_n, ts, substeps)
            else:
                z_next = imu_ahead(t, act.armed, act.rotor_thrusts_n, ts, substeps, (j + 1) * ts)
        if k < 0 or act.step is None:
            continue
        if k != len(p_log):  # (never in a flight: one step after another)
            logs.resize(k)
        if truth is _RUN_IN:  # the step that armed: the state it started from
            truth = world.carried_state(t)
        log_state(truth)
        sup = act.step.supervision
        log_law(sup.law is geometric)
        log_p(sup.p)
        log_psi(sup.psi)
        log_rotors(vehicle.rotor_thrusts.copy())  # (the vehicle updates it in place)
        ref = ap.last_reference.vector  # type: ignore[union-attr]
        log_ref(ref)
        if est_log is not None:
            est_log.append(_NO_ESTIMATE if flown_on is None else flown_on.vector)
            if nees_log is not None:
                nees_log.append(math.nan if flown_on is None else _nees(est, truth))  # type: ignore[arg-type]
        flown = k + 1
        ends = step_end_py(k, n)
        if ends & END_CHECK and off_course(truth, ref, limit2):
            status = ExitStatus.DIVERGED
            break
        if ends & END_DONE:
            break
    log = logs.flight_log(flown, ts)
    cpu_ns = int(c_meter[M_NS]) - c_start
    est_ns = int(e_meter[M_NS]) - e_start
    wall = time.perf_counter() - wall0
    ctrl = ap.controller

    veh = preset.vehicle
    power = rotor_power_w(log.rotor_n, veh.yaw_coeff_m, veh.k_f)
    duration = flown * ts
    hover = hover_power_w(veh.hover_thrust_n, veh.yaw_coeff_m, veh.k_f)
    result = FlightResult(
        trajectory=traj.name,
        law=choice.label,
        preset=preset.name,
        seed=seed,
        estimator=estimator,
        noise=noise if est is not None else "-",
        exit_status=status,
        duration_s=duration,
        rmse_m=rmse(log.x, log.x_ref),
        energy_kj=float(power.sum() * ts / 1e3),
        hover_floor_kj=hover * duration / 1e3,
        cpu_ms=cpu_ns / 1e6,
        cpu_us_per_step=cpu_ns / 1e3 / max(flown, 1),
        est_cpu_ms=est_ns / 1e6,
        max_thrust_n=float(log.rotor_n.sum(axis=1).max()) if flown else 0.0,
        wall_s=wall,
        events=list(ctrl.supervisor.events),
        log=log,
    )
    if est is not None and log.estimate is not None:
        _estimation_metrics(result, log.estimate, log.state, est)
    return result


def _nees(est: Estimator, truth: np.ndarray) -> float:
    """Normalised estimation error squared of position and velocity (6 dof)."""
    e = np.concatenate([est.ekf.p - truth[0:3], est.ekf.v - truth[3:6]])
    return float(e @ np.linalg.solve(est.ekf.P[0:6, 0:6], e))


def attitude_error_rad(q_est: np.ndarray, q_true: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between attitudes (..., 4): 2 acos |q_est . q_true|."""
    dot = np.abs(np.sum(np.asarray(q_est) * np.asarray(q_true), axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))


def _estimation_metrics(
    result: FlightResult, estimate: np.ndarray, truth: np.ndarray, est: Estimator
) -> None:
    result.est_pos_rmse_m = rmse(estimate[:, 0:3], truth[:, 0:3])
    result.est_vel_rmse_m_s = rmse(estimate[:, 3:6], truth[:, 3:6])
    att = attitude_error_rad(estimate[:, 6:10], truth[:, 6:10])
    result.est_att_rmse_deg = math.degrees(float(np.sqrt(np.mean(att**2)))) if att.size else 0.0
    rejected = est.rejected()
    rejected["non_finite"] = est.non_finite
    result.rejected = rejected
