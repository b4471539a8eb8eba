"""The paper's endurance and motor-adjustment claims, measured on our model.

The paper says the switching extends endurance "from 29 min to 42 min" and
cuts "motor speed adjustments from 50 Hz (geometric control) to 18-22 Hz"
(Sec. 5), defining neither. Ours, on flights of the Table 8 paths (paper
preset, EKF, the Table 8 laws):

- **endurance** [min]: the battery of ``sim.battery`` (the one the SITL's
  vehicle drains; preset ``BatteryParams``) emptied at the flight's mean
  electrical power, rotors (momentum theory over a figure of merit) plus
  avionics: E_pack / mean(P). Hover is the same at four equal rotors carrying
  the weight. Energy per flight is that mean power times the flight's length.
- **motor adjustment rate** [Hz]: control steps (100 Hz) on which some rotor's
  applied thrust moves by more than a threshold from the step before, per
  second flown; thresholds 1 % and 5 % of the rotor's maximum thrust
  (0.2 N and 1 N on the Table 5 airframe). The largest possible rate is the
  control rate, 100 Hz.

``sim reproduce power`` flies them (every path x law x seed) into ``power.csv``;
REPRODUCTION.md's block is rendered from that file, as the tables are from theirs.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mavcontract.presets import get_preset
from sim.battery import Battery
from sim.reproduce import paper

__all__ = [
    "THRESHOLDS",
    "adjustment_rate_hz",
    "hover_endurance_min",
    "endurance_min",
    "measure",
    "power_block",
    "rate_column",
    "save",
]

THRESHOLDS = (0.01, 0.05)  # of the rotor's maximum thrust
PATHS = ("T1", "T2", "T3", "T4", "T1F", "T3F")
LAWS = ("euler", "geometric", "switched")


def adjustment_rate_hz(rotor_n: np.ndarray, dt_s: float, step_n: float) -> float:
    """Steps per second on which some rotor thrust (N, 4) [N] changes by more than
    ``step_n`` [N] from the previous step; ``dt_s`` [s] the step."""
    if len(rotor_n) < 2:
        return 0.0
    moved = (np.abs(np.diff(rotor_n, axis=0)) > step_n).any(axis=1)
    return float(moved.sum() / (len(rotor_n) * dt_s))


def _battery() -> Battery:
    return Battery(get_preset("paper").battery)


def endurance_min(power_w: float) -> float:
    """Minutes [min] the full pack (the presets' battery) lasts at a mean electrical
    power ``power_w`` [W]."""
    return float(_battery().capacity_j) / power_w / 60.0


def mean_power_w(rotor_n: np.ndarray) -> float:
    """Mean electrical power [W] of the pack over thrust histories (N, 4) [N], armed."""
    bat = _battery()
    per_step = [bat.rotor_power_w(f) for f in rotor_n]
    return float(np.mean(per_step)) + bat.prm.avionics_w


def hover_endurance_min() -> tuple[float, float]:
    """Hover power [W] and the endurance [min] it gives on the full pack."""
    veh = get_preset("paper").vehicle
    bat = _battery()
    power = bat.rotor_power_w(np.full(4, veh.hover_thrust_n / 4.0)) + bat.prm.avionics_w
    return power, endurance_min(power)


def rate_column(threshold: float) -> str:
    """The ``power.csv`` column of the motor adjustment rate at ``threshold`` (of f_max)."""
    return f"rate_{100 * threshold:g}pct_hz"


#: the columns of ``power.csv`` (one row per flight), after which ``git_commit``
COLUMNS = ("trajectory", "law", "preset", "estimator", "seed", "exit_status", "duration_s",
           "power_w", "energy_kj", *map(rate_column, THRESHOLDS))  # fmt: skip


def measure(seeds: int, preset: str = "paper", estimator: str = "ekf") -> list[dict[str, Any]]:
    """Fly every path x law over seeds 0..``seeds - 1`` under ``preset`` on ``estimator``
    ("ekf" or "truth"); one row of :data:`COLUMNS` per flight (``sim reproduce power``
    writes them to ``power.csv``). The presets share one airframe and battery."""
    from autopilot.supervisor import Variant
    from sim.run import fly

    prm = get_preset(preset)
    f_max, ts = prm.vehicle.rotor_max_thrust_n, prm.sim.ts_s
    rows = []
    for path in PATHS:
        for law in LAWS:
            for seed in range(seeds):
                r = fly(path, Variant(law), prm, seed=seed, estimator=estimator)
                power = mean_power_w(r.log.rotor_n)
                rates = [adjustment_rate_hz(r.log.rotor_n, ts, th * f_max) for th in THRESHOLDS]
                values = (path, law, preset, estimator, seed, r.exit_status.name.lower(),
                          r.duration_s, power, power * r.duration_s / 1e3, *rates)  # fmt: skip
                rows.append(dict(zip(COLUMNS, values, strict=True)))
    return rows


def save(out: Path, rows: list[dict[str, Any]], commit: str) -> Path:
    """Write ``rows`` (of :func:`measure`) to ``out/power.csv`` with their commit."""
    out.mkdir(parents=True, exist_ok=True)
    path = out / "power.csv"
    tmp = path.with_name(path.name + ".tmp")
    pd.DataFrame([{**r, "git_commit": commit} for r in rows]).to_csv(
        tmp, index=False, float_format="%.6g"
    )
    os.replace(tmp, path)
    return path


def power_block(out: Path) -> str:
    """REPRODUCTION.md's endurance and motor-adjustment table, from ``out/power.csv``:
    means over seeds per path and law; endurance the full pack at the mean power."""
    rows = pd.read_csv(out / "power.csv")
    prm = get_preset("paper").battery
    hover_w, hover_min = hover_endurance_min()
    (e0, e1), (m0, m1) = paper.ENDURANCE_MIN, paper.MOTOR_ADJUSTMENT_HZ
    th = " | ".join(f"motor changes > {100 * t:g} % f_max [Hz]" for t in THRESHOLDS)
    lines = [
        f"| path | law | mean power [W] | energy per flight [kJ] | endurance [min] | {th} |",
        "|---|---|---|---|---|" + "---|" * len(THRESHOLDS),
        f"| paper (DJI, Sec. 5) | geometric -> proposed | | | {e0:g} -> {e1:g} "
        f"| {m0:g} -> {m1[0]:g}-{m1[1]:g} |" + " |" * (len(THRESHOLDS) - 1),
        f"| hover | - | {hover_w:.0f} | | {hover_min:.1f} |" + " |" * len(THRESHOLDS),
    ]
    for path in PATHS:
        for law in LAWS:
            runs = rows[(rows["trajectory"] == path) & (rows["law"] == law)]
            if runs.empty:
                continue
            completed = int((runs["exit_status"] == "complete").sum())
            done = "" if completed == len(runs) else f" ({completed}/{len(runs)} completed)"
            p = float(runs["power_w"].mean())
            rates = " | ".join(f"{runs[rate_column(t)].mean():.1f}" for t in THRESHOLDS)
            lines.append(
                f"| {path}{done} | {law} | {p:.0f} | {runs['energy_kj'].mean():.2f} | "
                f"{endurance_min(p):.2f} | {rates} |"
            )
    seeds = rows["seed"].nunique()
    commit = ", ".join(sorted(set(rows["git_commit"].astype(str))))
    presets = sorted(set(rows["preset"].astype(str)))
    estimators = sorted(set(rows["estimator"].astype(str)))
    flags = "".join(f" --preset {p}" for p in presets if presets != ["paper"])
    flags += "" if estimators == ["ekf"] else " --estimator truth"
    flown = f"{', '.join(presets)} preset, " + ", ".join(
        "EKF" if e == "ekf" else "true state" for e in estimators
    )
    return (
        "\n".join(lines)
        + f"\n\nPack {prm.capacity_wh:g} Wh ({prm.cells}S), rotor radius {prm.rotor_radius_m:g} m, "
        f"figure of merit {prm.figure_of_merit:g}, avionics {prm.avionics_w:g} W "
        f"(`BatteryParams`); means over seeds 0-{seeds - 1}, {flown}.\n\n"
        f"_Made by `sim reproduce power --seeds {seeds}{flags}` ({len(rows)} flights, "
        f"commit {commit})._\n"
    )
