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

import numpy as np

from autopilot.control.rotation import euler_to_quat
from autopilot.control.types import State
from autopilot.controller import FlightController
from autopilot.estimation.estimator import Estimator, Kind, Measurement
from autopilot.params import NOISE_PRESETS, Preset, SensorParams
from autopilot.supervisor import Event, Law, Variant
from autopilot.trajectory import Trajectory, make_trajectory
from sim.metrics import hover_power_w, rmse, rotor_power_w
from sim.sensors import Reading, SensorSuite
from sim.vehicle import Vehicle, world_to_body
from sim.wind import Gust, wind_for

__all__ = ["ExitStatus", "FlightLog", "FlightResult", "fly"]


class ExitStatus(enum.Enum):
    """Why a flight ended."""

    COMPLETE = "completed"
    DIVERGED = "diverged: tracking error over the limit"
    NONFINITE = "state became non-finite"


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


def initial_state(traj: Trajectory, preset: Preset, rng: np.random.Generator) -> np.ndarray:
    """On the reference at t = 0 with its velocity, level, plus seeded offsets."""
    ref = traj.sample(0.0)
    off = preset.offsets
    s = np.zeros(13)
    s[0:3] = ref.x + rng.normal(0.0, off.position_m, 3)
    s[3:6] = ref.x_dot
    roll, pitch, yaw = rng.normal(0.0, off.attitude_rad, 3)
    s[6:10] = euler_to_quat(roll, pitch, ref.yaw + yaw)
    return s


def warm_up(preset: Preset) -> None:
    """Load (or compile) every numba kernel once, so no flight times the JIT."""
    vehicle = Vehicle(preset.vehicle)
    state = State(vehicle.state)
    ref = make_trajectory("T4").sample(0.0)
    for variant in (Variant.EULER, Variant.GEOMETRIC):
        res = FlightController(preset, variant).step(0.0, state, ref)
        vehicle.step(res.rotor_thrusts_n, preset.sim.ts_s)
    sens = NOISE_PRESETS["mems"]
    ekf = Estimator(sens, preset.estimator, preset.vehicle.gravity_m_s2).ekf
    ekf.initialize(np.zeros(3), np.zeros(3), vehicle.state[6:10], np.zeros(3), np.zeros(3),
                   np.ones(15))  # fmt: skip
    ekf.propagate(vehicle.specific_force(), np.zeros(3), preset.sim.ts_s)
    ekf.update_gps(np.zeros(6))
    ekf.update_baro(0.0)
    ekf.update_mag(np.asarray(sens.mag_field_ned))


_KINDS = {k.value: k for k in Kind}


def to_measurement(r: Reading) -> Measurement:
    """The autopilot's view of a simulated sensor reading."""
    return Measurement(_KINDS[r.kind], r.t, r.z, r.fix_type)


def align_on_run_in(sensors: SensorSuite, est: Estimator, s0: np.ndarray, preset: Preset) -> float:
    """Feed the estimator a straight, level, constant-velocity run-in that ends
    at ``s0`` (13,); returns its duration [s], the sensor time of the release."""
    ts = preset.sim.ts_s
    n = int(math.ceil(preset.estimator.align_s / ts)) + 1
    t_release = n * ts
    f_body = world_to_body(s0[6:10]) @ np.array([0.0, 0.0, -preset.vehicle.gravity_m_s2])
    truth = s0.copy()
    truth[10:13] = 0.0
    for j in range(n):
        tau = j * ts
        truth[0:3] = s0[0:3] - s0[3:6] * (t_release - tau)
        for r in sensors.sample(tau, truth, f_body):
            est.push(to_measurement(r))
        est.step(tau)
    if not est.aligned:
        raise RuntimeError("estimator did not align on the run-in")
    return t_release


def fly(
    trajectory: str | Trajectory,
    variant: Variant,
    preset: Preset,
    seed: int = 0,
    wind: Gust | None = None,
    duration_s: float | None = None,
    estimator: str = "truth",
    noise: str = "mems",
    record_nees: bool = False,
    filter_noise: SensorParams | None = None,
    sensors_hook: Callable[[float, list[Reading]], list[Reading]] | None = None,
) -> FlightResult:
    """Fly ``trajectory`` with the law ``variant`` under ``preset``.

    ``wind`` defaults to the scenario's own (T3: the lateral gust); the flight
    lasts the trajectory's duration unless ``duration_s`` is given, and ends
    early if the state turns non-finite or the tracking error exceeds
    ``preset.sim.diverged_error_m``. ``estimator`` is ``"truth"`` or ``"ekf"``
    (with the ``noise`` preset of the sensors; the filter assumes the same
    figures unless ``filter_noise`` says otherwise); ``sensors_hook(t, readings)``
    may alter the readings (tests inject outliers and dropouts with it).
    """
    if estimator not in ("truth", "ekf"):
        raise ValueError(f"estimator must be 'truth' or 'ekf', not {estimator!r}")
    traj = make_trajectory(trajectory) if isinstance(trajectory, str) else trajectory
    if wind is None:
        wind = wind_for(traj.name)
    ts = preset.sim.ts_s
    n = int(round((duration_s if duration_s is not None else traj.duration_s) / ts))
    grid = traj.grid(np.arange(n) * ts)
    rng = np.random.default_rng(seed)

    warm_up(preset)
    vehicle = Vehicle(preset.vehicle, initial_state(traj, preset, rng))
    vehicle.rotor_thrusts[:] = preset.vehicle.hover_thrust_n / 4.0  # it was flying: hovering thrust
    ctrl = FlightController(preset, variant)
    ctrl.reset(0.0)
    est: Estimator | None = None
    sensors: SensorSuite | None = None
    t_release = 0.0
    if estimator == "ekf":
        sens_prm = NOISE_PRESETS[noise]
        sensors = SensorSuite(sens_prm, np.random.default_rng([seed, 1]))
        assumed = sens_prm if filter_noise is None else filter_noise
        est = Estimator(assumed, preset.estimator, preset.vehicle.gravity_m_s2)
        t_release = align_on_run_in(sensors, est, vehicle.state, preset)

    state_log = np.full((n, 13), np.nan)
    est_log = np.full((n, 13), np.nan) if est is not None else None
    nees_log = np.full(n, np.nan) if record_nees and est is not None else None
    rotor_log = np.zeros((n, 4))
    law_log = np.zeros(n, dtype=np.int8)
    p_log = np.zeros(n)
    psi_log = np.zeros(n)
    zero = np.zeros(3)
    substeps = preset.sim.substeps
    limit2 = preset.sim.diverged_error_m**2
    status = ExitStatus.COMPLETE
    geometric = Law.GEOMETRIC
    cpu_ns = est_ns = 0
    flown = 0
    clock = time.perf_counter_ns
    wall0 = time.perf_counter()
    for k in range(n):
        s = vehicle.state
        t = k * ts
        ref = grid.at(k)
        force = zero if wind is None else wind.force(t)
        if est is not None and sensors is not None:
            readings = sensors.sample(t_release + t, s, vehicle.specific_force(force))
            if sensors_hook is not None:
                readings = sensors_hook(t, readings)
            e0 = clock()
            for r in readings:
                est.push(to_measurement(r))
            flown_on = est.step(t_release + t)
            est_ns += clock() - e0
            assert flown_on is not None  # aligned before the loop
            est_log[k] = flown_on.vector  # type: ignore[index]
            if nees_log is not None:
                nees_log[k] = _nees(est, s)
        else:
            flown_on = State(s)
        c0 = clock()
        try:
            res = ctrl.step(t, flown_on, ref)
        except ValueError:  # the state (or its estimate) is no longer finite
            status = ExitStatus.NONFINITE
            break
        cpu_ns += clock() - c0
        state_log[k] = s
        sup = res.supervision
        law_log[k] = sup.law is geometric
        p_log[k] = sup.p
        psi_log[k] = sup.psi
        vehicle.step(res.rotor_thrusts_n, ts, force, substeps)
        rotor_log[k] = vehicle.rotor_thrusts
        flown = k + 1
        if k % 10 == 0:
            e = s[0:3] - ref.x
            if e.dot(e) > limit2:
                status = ExitStatus.DIVERGED
                break
    wall = time.perf_counter() - wall0

    sl = slice(0, flown)
    log = FlightLog(
        np.arange(flown) * ts, state_log[sl], grid.x[sl], rotor_log[sl], law_log[sl],
        p_log[sl], psi_log[sl],
        None if est_log is None else est_log[sl], None if nees_log is None else nees_log[sl],
    )  # fmt: skip
    veh = preset.vehicle
    power = rotor_power_w(log.rotor_n, veh.yaw_coeff_m, veh.k_f)
    duration = flown * ts
    hover = hover_power_w(veh.hover_thrust_n, veh.yaw_coeff_m, veh.k_f)
    result = FlightResult(
        trajectory=traj.name,
        law=variant.value,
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
