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
"""

from __future__ import annotations

import statistics
from dataclasses import dataclass

import numpy as np

from mavcontract.presets import get_preset
from sim.battery import Battery
from sim.reproduce import paper

__all__ = ["THRESHOLDS", "PowerFigures", "adjustment_rate_hz", "hover_endurance_min", "measure"]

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
    return power, bat.capacity_j / power / 60.0


@dataclass(frozen=True)
class PowerFigures:
    """Means over seeds of one path flown by one law."""

    path: str
    law: str
    flights: int
    completed: int
    duration_s: float
    power_w: float
    energy_kj: float
    endurance_min: float
    rates_hz: tuple[float, ...]  # per THRESHOLDS


def measure(seeds: int = 3) -> list[PowerFigures]:
    """Fly every path x law over ``seeds`` seeds (paper preset, EKF) and measure."""
    from autopilot.supervisor import Variant
    from sim.run import ExitStatus, fly

    preset = get_preset("paper")
    f_max, ts = preset.vehicle.rotor_max_thrust_n, preset.sim.ts_s
    capacity_j = _battery().capacity_j
    out = []
    for path in PATHS:
        for law in LAWS:
            runs = [fly(path, Variant(law), preset, seed=s, estimator="ekf") for s in range(seeds)]
            power = [mean_power_w(r.log.rotor_n) for r in runs]
            rates = [
                statistics.mean(adjustment_rate_hz(r.log.rotor_n, ts, th * f_max) for r in runs)
                for th in THRESHOLDS
            ]
            p = statistics.mean(power)
            out.append(
                PowerFigures(
                    path, law, len(runs),
                    sum(r.exit_status is ExitStatus.COMPLETE for r in runs),
                    statistics.mean(r.duration_s for r in runs), p,
                    statistics.mean(pw * r.duration_s for pw, r in zip(power, runs, strict=True))
                    / 1e3,
                    capacity_j / p / 60.0, tuple(rates),
                )
            )  # fmt: skip
    return out


def power_block(seeds: int = 3) -> str:
    """REPRODUCTION.md's endurance and motor-adjustment table."""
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
    for f in measure(seeds):
        done = "" if f.completed == f.flights else f" ({f.completed}/{f.flights} completed)"
        rates = " | ".join(f"{r:.1f}" for r in f.rates_hz)
        lines.append(
            f"| {f.path}{done} | {f.law} | {f.power_w:.0f} | {f.energy_kj:.2f} | "
            f"{f.endurance_min:.2f} | {rates} |"
        )
    return (
        "\n".join(lines)
        + f"\n\nPack {prm.capacity_wh:g} Wh ({prm.cells}S), rotor radius {prm.rotor_radius_m:g} m, "
        f"figure of merit {prm.figure_of_merit:g}, avionics {prm.avionics_w:g} W "
        "(`BatteryParams`); means over seeds 0-"
        f"{seeds - 1}, paper preset, EKF.\n\n_Made by `sim reproduce report` "
        f"({len(PATHS) * len(LAWS) * seeds} flights, flown by `sim.reproduce.power`)._\n"
    )
