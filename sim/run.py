"""In-process flight: vehicle model and flight controller in one loop, no sockets.

``fly(...)`` is a plain function that returns the histories, metrics and an
:class:`ExitStatus`; the CLI (``sim run``) and the benchmarks call it.
The laws fly on true state here (the estimator issue adds the EKF).
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.rotation import euler_to_quat
from autopilot.control.types import State
from autopilot.controller import FlightController
from autopilot.params import Preset
from autopilot.supervisor import Event, Law, Variant
from autopilot.trajectory import Trajectory, make_trajectory
from sim.metrics import hover_power_w, rmse, rotor_power_w
from sim.vehicle import Vehicle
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
    x: np.ndarray
    x_ref: np.ndarray
    rotor_n: np.ndarray
    law: np.ndarray  # 0 euler, 1 geometric
    p: np.ndarray
    psi: np.ndarray


@dataclass
class FlightResult:
    """Outcome and metrics of one flight."""

    trajectory: str
    law: str
    preset: str
    seed: int
    exit_status: ExitStatus
    duration_s: float
    rmse_m: float
    energy_kj: float
    hover_floor_kj: float
    cpu_ms: float
    cpu_us_per_step: float
    max_thrust_n: float
    wall_s: float
    events: list[Event]
    log: FlightLog = field(repr=False)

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
        return {
            "trajectory": self.trajectory,
            "law": self.law,
            "preset": self.preset,
            "seed": self.seed,
            "exit_status": self.exit_status.name.lower(),
            "duration_s": round(self.duration_s, 6),
            "rmse_m": self.rmse_m,
            "energy_kj": self.energy_kj,
            "hover_floor_kj": self.hover_floor_kj,
            "cpu_ms": self.cpu_ms,
            "cpu_us_per_step": self.cpu_us_per_step,
            "switches": self.switches,
            "events": [e.as_dict() for e in self.events],
            "max_thrust_n": self.max_thrust_n,
            "wall_s": self.wall_s,
            "realtime_factor": self.realtime_factor,
        }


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


def fly(
    trajectory: str | Trajectory,
    variant: Variant,
    preset: Preset,
    seed: int = 0,
    wind: Gust | None = None,
    duration_s: float | None = None,
) -> FlightResult:
    """Fly ``trajectory`` with the law ``variant`` under ``preset``.

    ``wind`` defaults to the scenario's own (T3: the lateral gust); the flight
    lasts the trajectory's duration unless ``duration_s`` is given, and ends
    early if the state turns non-finite or the tracking error exceeds
    ``preset.sim.diverged_error_m``.
    """
    traj = make_trajectory(trajectory) if isinstance(trajectory, str) else trajectory
    if wind is None:
        wind = wind_for(traj.name)
    ts = preset.sim.ts_s
    n = int(round((duration_s if duration_s is not None else traj.duration_s) / ts))
    grid = traj.grid(np.arange(n) * ts)
    rng = np.random.default_rng(seed)

    warm_up(preset)
    vehicle = Vehicle(preset.vehicle, initial_state(traj, preset, rng))
    ctrl = FlightController(preset, variant)
    ctrl.reset(0.0)

    state_log = np.full((n, 13), np.nan)
    rotor_log = np.zeros((n, 4))
    law_log = np.zeros(n, dtype=np.int8)
    p_log = np.zeros(n)
    psi_log = np.zeros(n)
    zero = np.zeros(3)
    substeps = preset.sim.substeps
    limit2 = preset.sim.diverged_error_m**2
    status = ExitStatus.COMPLETE
    geometric = Law.GEOMETRIC
    cpu_ns = 0
    flown = 0
    clock = time.perf_counter_ns
    wall0 = time.perf_counter()
    for k in range(n):
        s = vehicle.state
        t = k * ts
        ref = grid.at(k)
        c0 = clock()
        try:
            res = ctrl.step(t, State(s), ref)
        except ValueError:  # the vehicle state is no longer finite
            status = ExitStatus.NONFINITE
            break
        cpu_ns += clock() - c0
        state_log[k] = s
        sup = res.supervision
        law_log[k] = sup.law is geometric
        p_log[k] = sup.p
        psi_log[k] = sup.psi
        vehicle.step(res.rotor_thrusts_n, ts, zero if wind is None else wind.force(t), substeps)
        rotor_log[k] = vehicle.rotor_thrusts
        flown = k + 1
        if k % 10 == 0:
            e = s[0:3] - ref.x
            if e.dot(e) > limit2:
                status = ExitStatus.DIVERGED
                break
    wall = time.perf_counter() - wall0
    return _result(
        traj, variant, preset, seed, status, flown, ts, grid.x, state_log[:, 0:3], rotor_log,
        law_log, p_log, psi_log, cpu_ns, wall, list(ctrl.supervisor.events),
    )  # fmt: skip


def _result(
    traj: Trajectory,
    variant: Variant,
    preset: Preset,
    seed: int,
    status: ExitStatus,
    flown: int,
    ts: float,
    x_ref: np.ndarray,
    x_log: np.ndarray,
    rotor_log: np.ndarray,
    law_log: np.ndarray,
    p_log: np.ndarray,
    psi_log: np.ndarray,
    cpu_ns: int,
    wall: float,
    events: list[Event],
) -> FlightResult:
    veh = preset.vehicle
    sl = slice(0, flown)
    power = rotor_power_w(rotor_log[sl], veh.yaw_coeff_m, veh.k_f)
    duration = flown * ts
    hover = hover_power_w(veh.hover_thrust_n, veh.yaw_coeff_m, veh.k_f)
    log = FlightLog(
        np.arange(flown) * ts, x_log[sl], x_ref[sl], rotor_log[sl], law_log[sl],
        p_log[sl], psi_log[sl],
    )  # fmt: skip
    return FlightResult(
        trajectory=traj.name,
        law=variant.value,
        preset=preset.name,
        seed=seed,
        exit_status=status,
        duration_s=duration,
        rmse_m=rmse(x_log[sl], x_ref[sl]),
        energy_kj=float(power.sum() * ts / 1e3),
        hover_floor_kj=hover * duration / 1e3,
        cpu_ms=cpu_ns / 1e6,
        cpu_us_per_step=cpu_ns / 1e3 / max(flown, 1),
        max_thrust_n=float(rotor_log[sl].sum(axis=1).max()) if flown else 0.0,
        wall_s=wall,
        events=events,
        log=log,
    )
