"""Monte Carlo campaigns: independent flights as Dask tasks, one tidy row each.

A :class:`FlightSpec` names one flight completely (trajectory, law, preset,
estimator, seed, an optional P_th, whether Table 9's measurement noise is on),
so a task is a pure function of its spec: the same specs give the same rows on
one process, on a LocalCluster or on a remote cluster. What the seed drives:

- sensor noise of the EKF's sensors and the initial position/attitude offsets
  (``sim.run.fly``: ``default_rng([seed, 1])`` and ``default_rng(seed)``);
- the phase of the T3/T3F gust, uniform on [0, 2 pi) (``default_rng([seed, 3])``);
- Table 9's trajectory measurement noise (``default_rng([seed, 9])``,
  see :mod:`sim.reproduce.noise`).

Timing columns (``cpu_ms``, ``cpu_us_per_step``, ``wall_s``) are measured, so
they differ between runs; every other column is reproduced exactly.
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.control.custom import LawChoice
from autopilot.control.rotation import quat_to_euler
from mavcontract.presets import get_preset
from sim.reproduce.definitions import critical_intervals, judge
from sim.reproduce.noise import TABLE9_NOISE

__all__ = [
    "TIMING_COLUMNS",
    "FlightSpec",
    "dask_client",
    "expand",
    "git_commit",
    "run_campaign",
    "run_flight",
]

TIMING_COLUMNS = ("cpu_ms", "cpu_us_per_step", "wall_s")
#: the true state at the first switch to geometric (what Psi saw then)
SWITCH_STATE_COLUMNS = ("switch_p_rad_s", "switch_q_rad_s", "switch_r_rad_s", "switch_tilt_deg")


@dataclass(frozen=True)
class FlightSpec:
    """One flight of a campaign."""

    table: str
    trajectory: str
    law: str  # a Variant value (euler | geometric | switched | proactive | attitude) or a
    # user's law flown alone, package.module:Class (autopilot.control.custom)
    preset: str = "paper"
    estimator: str = "ekf"
    seed: int = 0
    p_th: float | None = None  # None: the preset's
    measurement_noise: bool = False  # Table 9's noise on what the supervisor measures
    keep_trace: bool = False  # return the histories too (figures)
    euler_law: str | None = None  # a user's law on the Euler side of a switching rule
    geometric_law: str | None = None  # ... on the geometric side
    at_rest: bool = False  # start hovering at the path's first point, not on it at speed
    speed_scale: float = 1.0  # fly the path this many times as fast (sim.reproduce.scaled)
    lookahead_s: float = 0.0  # the supervisor measures the reference this far ahead [s]
    hysteresis: float | None = None  # switch back under this fraction of P_th (None: preset's)
    burst_scale: float = 1.0  # Table 9's noise burst sigma times this (with measurement_noise)

    @property
    def choice(self) -> LawChoice:
        """The law(s) this flight flies."""
        return LawChoice.parse(self.law, self.euler_law, self.geometric_law)


def gust_phase(seed: int) -> float:
    """The seeded phase [rad] of the T3/T3F gust."""
    return float(np.random.default_rng([seed, 3]).uniform(0.0, 2.0 * math.pi))


def run_flight(spec: FlightSpec) -> dict[str, Any]:
    """Fly ``spec``; return its row (and, with ``keep_trace``, a ``"trace"`` dict)."""
    from sim.reproduce.scaled import demanded_thrust_ratio, scaled
    from sim.run import fly
    from sim.wind import wind_for

    preset = get_preset(spec.preset)
    sup = preset.supervisor
    if spec.p_th is not None:
        sup = dataclasses.replace(sup, p_th=spec.p_th)
    if spec.hysteresis is not None:
        sup = dataclasses.replace(sup, hysteresis=spec.hysteresis)
    preset = dataclasses.replace(preset, supervisor=sup)
    traj = scaled(spec.trajectory, spec.speed_scale)
    ts = preset.sim.ts_s
    phase = gust_phase(spec.seed)
    wind = wind_for(traj.name, phase)
    offsets = None
    if spec.measurement_noise:
        n = int(round(traj.duration_s / ts))
        noise = dataclasses.replace(
            TABLE9_NOISE, burst_sigma_m_s2=TABLE9_NOISE.burst_sigma_m_s2 * spec.burst_scale
        )
        offsets = noise.position_offsets(n, ts, np.random.default_rng([spec.seed, 9]))
    choice = spec.choice
    res = fly(
        traj,
        choice,
        preset,
        seed=spec.seed,
        wind=wind,
        estimator=spec.estimator,
        supervisor_offsets=offsets,
        at_rest=spec.at_rest,
        lookahead_s=spec.lookahead_s,
    )
    intervals = critical_intervals(traj, ts, preset.vehicle.gravity_m_s2)
    verdict = judge([(e.t, e.kind, e.reason) for e in res.events], intervals)
    row: dict[str, Any] = {
        "table": spec.table,
        "trajectory": traj.name,
        "base_trajectory": spec.trajectory,
        "demand_ratio": demanded_thrust_ratio(traj, preset.vehicle),
        "law": choice.label,
        "preset": spec.preset,
        "estimator": spec.estimator,
        "seed": spec.seed,
        "p_th": preset.supervisor.p_th,
        "measurement_noise": spec.measurement_noise,
        "at_rest": spec.at_rest,
        "speed_scale": spec.speed_scale,
        "lookahead_s": spec.lookahead_s,
        "hysteresis": preset.supervisor.hysteresis,
        "burst_scale": spec.burst_scale,
        "gust_phase_rad": phase if wind is not None else math.nan,
        "exit_status": res.exit_status.name.lower(),
        "duration_s": res.duration_s,
        "rmse_m": res.rmse_m,
        "energy_kj": res.energy_kj,
        "hover_floor_kj": res.hover_floor_kj,
        "max_thrust_n": res.max_thrust_n,
        "max_height_error_m": _max_height_error(res.log.x, res.log.x_ref),
        "ground_strike_s": _ground_strike(res.log.t, res.log.x, res.log.x_ref),
        "switches": res.switches,
        "switches_up": verdict.switches,
        "false_switches": verdict.false_switches,
        "false_percent": verdict.false_percent,
        "missed": verdict.missed,
        "delay_ms": _mean_ms(verdict.delays_s),
        "lead_warning_to_switch_ms": _mean_ms(verdict.lead_to_switch_s),
        "lead_warning_to_critical_ms": _mean_ms(verdict.lead_to_critical_s),
        "events": len(res.events),
        "warnings": sum(e.kind == "warning" for e in res.events),
        "first_switch_s": next((e.t for e in res.events if e.kind == "switch"), math.nan),
        **_at_first_switch(res),
        "psi_medium_s": _first_at_or_over(res.log.t, res.log.psi, preset.supervisor.psi_medium),
        "psi_high_s": _first_at_or_over(res.log.t, res.log.psi, preset.supervisor.psi_high),
        "est_pos_rmse_m": res.est_pos_rmse_m,
        "law_fault": "" if res.law_fault is None else res.law_fault.reason,
        "cpu_ms": res.cpu_ms,
        "cpu_us_per_step": res.cpu_us_per_step,
        "wall_s": res.wall_s,
    }
    if spec.keep_trace:
        log = res.log
        row["trace"] = {
            "t": log.t,
            "x": log.x,
            "x_ref": log.x_ref,
            "q": log.state[:, 6:10],
            "rates": log.state[:, 10:13],
            "law": log.law,
            "p": log.p,
            "psi": log.psi,
            "thrust_n": log.rotor_n.sum(axis=1),
            "events": [(e.t, e.kind, e.p, e.psi, e.reason) for e in res.events],
        }
    return row


def _at_first_switch(res: Any) -> dict[str, float]:
    """Body rates p, q, r [rad/s] and tilt [deg] (truth) at the first switch to geometric."""
    t = next((e.t for e in res.events if e.kind == "switch"), None)
    log = res.log
    if t is None or not len(log.t):
        return dict.fromkeys(SWITCH_STATE_COLUMNS, math.nan)
    k = min(int(round(t / (log.t[1] - log.t[0]))) if len(log.t) > 1 else 0, len(log.t) - 1)
    roll, pitch, _ = quat_to_euler(log.state[k, 6:10])
    tilt = math.degrees(math.acos(max(-1.0, min(1.0, math.cos(roll) * math.cos(pitch)))))
    p, q, r = (float(x) for x in log.state[k, 10:13])
    return dict(zip(SWITCH_STATE_COLUMNS, (p, q, r, tilt), strict=True))


def _first_at_or_over(t: np.ndarray, values: np.ndarray, level: float) -> float:
    """First time [s] ``values`` reach ``level`` (NaN if never): Figure 6's Psi timings."""
    hit = values >= level
    return float(t[np.argmax(hit)]) if hit.any() else math.nan


def _mean_ms(values_s: Sequence[float]) -> float:
    return 1e3 * float(np.mean(values_s)) if len(values_s) else math.nan


def _max_height_error(x: np.ndarray, x_ref: np.ndarray) -> float:
    return float(np.max(np.abs(x[:, 2] - x_ref[:, 2]))) if len(x) else math.nan


def _ground_strike(t: np.ndarray, x: np.ndarray, x_ref: np.ndarray) -> float:
    """First time [s] the vehicle is on the ground (altitude under 5 cm, NED z > -0.05 m)
    while the reference is over 1 m up; NaN if it never is."""
    down = (x[:, 2] > -0.05) & (x_ref[:, 2] < -1.0)
    return float(t[np.argmax(down)]) if down.any() else math.nan


def git_commit(root: Path | None = None) -> str:
    """Short commit of the code that ran (``+dirty`` if modified; ``unknown`` outside git)."""
    where = root or Path(__file__).resolve().parents[2]

    def git(*args: str) -> str:
        run = subprocess.run(
            ["git", *args], cwd=where, capture_output=True, text=True, timeout=10, check=True
        )
        return run.stdout.strip()

    try:
        head = git("rev-parse", "--short", "HEAD")
        dirty = git("status", "--porcelain", "--untracked-files=no")
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return head + ("+dirty" if dirty else "")


@contextmanager
def dask_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A Dask client for the campaigns, closed on exit; ``None`` for ``workers=0``.

    ``scheduler``: the address of an existing cluster (``tcp://host:8786``);
    otherwise a LocalCluster of ``workers`` processes (one thread each; default
    one per core) lives as long as the context. ``workers=0`` means no Dask:
    flights run in this process (the baseline the speed-up is measured against).
    """
    if workers == 0 and scheduler is None:
        yield None
        return
    from distributed import Client, LocalCluster

    cluster = None
    if scheduler is None:
        cluster = LocalCluster(
            n_workers=workers or os.cpu_count() or 1,
            threads_per_worker=1,
            host="127.0.0.1",
            processes=True,
            dashboard_address=None,
            silence_logs=40,
        )
    client = Client(cluster if cluster is not None else scheduler, timeout="30s")
    try:
        yield client
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def run_campaign(
    specs: Sequence[FlightSpec],
    client: Any = None,
    on_done: Callable[[int, int], None] | None = None,
) -> list[dict[str, Any]]:
    """Fly every spec as a task of ``client`` (``None``: in this process); rows come
    back in the order of ``specs``. ``on_done(done, total)`` reports progress."""
    total = len(specs)
    report = on_done or (lambda done, total: None)
    if client is None:
        serial = []
        for i, spec in enumerate(specs):
            serial.append(run_flight(spec))
            report(i + 1, total)
        return serial
    from distributed import as_completed

    futures = client.map(run_flight, list(specs), pure=False)
    index = {f.key: i for i, f in enumerate(futures)}
    rows: list[dict[str, Any] | None] = [None] * total
    for done, fut in enumerate(as_completed(futures), start=1):
        rows[index[fut.key]] = fut.result()
        report(done, total)
    return [r for r in rows if r is not None]


def expand(
    table: str,
    trajectories: Iterable[str],
    laws: Iterable[str],
    seeds: int,
    **common: Any,
) -> list[FlightSpec]:
    """Every (trajectory, law, seed) combination; seed 0 keeps its trace."""
    return [
        FlightSpec(table, traj, law, seed=seed, keep_trace=seed == 0, **common)
        for traj in trajectories
        for law in laws
        for seed in range(seeds)
    ]
