"""REPRODUCTION.md's generated blocks, refreshed in place from the campaign CSVs.

The report is prose we write plus tables this module writes. Each table lives
between ``<!-- generated: NAME -->`` and ``<!-- end: NAME -->``; :func:`refresh`
rewrites only those blocks, so the prose around them is kept as written.
Every block ends with the command that made it and the commit it ran at.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pandas as pd

from sim.reproduce import paper
from sim.reproduce.store import from_results, load_rows
from sim.reproduce.tables import summarise

__all__ = ["BLOCKS", "refresh", "render"]

LAW_NAMES = {
    "euler": "Euler PD",
    "geometric": "geometric",
    "switched": "switched",
    "proactive": "proactive only",
    "attitude": "attitude only",
}


def _pm(mean: float, std: float, digits: int) -> str:
    if not math.isfinite(mean):
        return "-"
    if not math.isfinite(std):
        return f"{mean:.{digits}f}"
    return f"{mean:.{digits}f} ± {std:.{digits}f}"


def _num(value: float, digits: int) -> str:
    return f"{value:.{digits}f}" if math.isfinite(value) else "-"


def _cell(frame: pd.DataFrame, key: tuple[str, str], column: str) -> float:
    """frame.loc[key, column], NaN where that configuration was not flown."""
    return float(frame.loc[key, column]) if key in frame.index else math.nan


def _made_by(rows: pd.DataFrame, table: str) -> str:
    seeds = rows["seed"].nunique()
    presets = sorted(set(rows["preset"]))
    default = ["paper", "tuned"] if table in ("table8", "atrest") else ["paper"]
    flag = "" if presets == default else "".join(f" --preset {p}" for p in presets)
    est = "" if set(rows["estimator"]) == {"ekf"} else " --estimator truth"
    commit = ", ".join(sorted(set(rows["git_commit"].astype(str))))
    return (
        f"\n_Made by `sim reproduce {table} --seeds {seeds}{flag}{est}` "
        f"({len(rows)} flights, commit {commit})._\n"
    )


def table8_block(out: Path, preset: str) -> str:
    rows = load_rows(out, "table8")
    rows = rows[rows["preset"] == preset]
    s = summarise("table8", rows).set_index(["trajectory", "law"])
    laws = ("euler", "geometric", "switched")
    lines = [
        "| path | metric | Euler PD | geometric | switched | paper (E / G / proposed) "
        "| switched vs geometric: paper / ours |",
        "|---|---|---|---|---|---|---|",
    ]
    for traj in dict.fromkeys(rows["trajectory"]):
        for metric, label, digits in (
            ("rmse_m", "RMSE [m]", 3),
            ("energy_kj", "energy [kJ]", 2),
            ("cpu_ms", "CPU [ms]", 0),
            ("switches", "switches", 1),
        ):
            ours = [
                _pm(
                    _cell(s, (traj, law), f"{metric}_mean"),
                    _cell(s, (traj, law), f"{metric}_std"),
                    digits,
                )
                for law in laws
            ]
            theirs = paper.TABLE8.get(metric, {}).get(traj)
            ref = " / ".join(f"{m:g} ± {sd:g}" for m, sd in theirs) if theirs else "-"
            gain = paper.TABLE8_IMPROVEMENT.get(metric, {}).get(traj)
            geo = _cell(s, (traj, "geometric"), f"{metric}_mean")
            sw = _cell(s, (traj, "switched"), f"{metric}_mean")
            mine = 100.0 * (geo - sw) / geo if geo else math.nan
            vs = f"{gain:+.1f} % / {mine:+.1f} %" if gain is not None else "-"
            lines.append(f"| {traj} | {label} | {' | '.join(ours)} | {ref} | {vs} |")
        floor = s.xs(traj, level="trajectory")["hover_floor_kj"].mean()
        done = int(s.xs(traj, level="trajectory")["completed"].sum())
        total = int(s.xs(traj, level="trajectory")["flights"].sum())
        strikes = [
            int(_cell(s, (traj, law), "ground_strikes")) if (traj, law) in s.index else 0
            for law in laws
        ]
        lines.append(
            f"| {traj} | flights that hit the ground | {' | '.join(map(str, strikes))} | - | |"
        )
        lines.append(
            f"| {traj} | hover floor [kJ]; completed | {floor:.2f} | | | {done}/{total} | |"
        )
    return "\n".join(lines) + "\n" + _made_by(rows, "table8")


def table6_block(out: Path) -> str:
    rows = load_rows(out, "table6")
    s = summarise("table6", rows)
    per_flight = rows["false_switches"] / (rows["duration_s"] / 60.0)
    spread = per_flight.groupby([rows["preset"], rows["law"], rows["p_th"]]).std()
    lines = [
        "| P_th | rule | false switches [1/min] | delay [ms] | missed | score S "
        "| paper (false/min, ms, S) |",
        "|---|---|---|---|---|---|---|",
    ]
    for _, r in s.sort_values(["p_th", "law"]).iterrows():
        theirs = paper.TABLE6.get(round(float(r["p_th"]), 2))
        ref = f"{theirs[0]:g}, {theirs[1]:g}, {theirs[2]:g}" if theirs else ""
        if r["law"] != "switched":  # the paper's rows are its proposed (dual) method
            ref = ""
        false_rate = _pm(r["false_per_min"], float(spread[(r["preset"], r["law"], r["p_th"])]), 2)
        lines.append(
            f"| {r['p_th']:.2f} | {LAW_NAMES[r['law']]} | {false_rate} | "
            f"{_pm(r['delay_ms'], r['delay_ms_std'], 0)} | {int(r['missed'])} | "
            f"{_num(r['score'], 2)} | {ref} |"
        )
    note = (
        "\n\n± : standard deviation over the seeds (the false-switch rate per flight; 0.00 "
        "where every seed gives the same count). Missed: critical intervals of all seeds "
        "together. S has no spread: Table 6's formula scores the pooled rate and mean "
        "delay of each row against the whole column."
    )
    return "\n".join(lines) + note + "\n" + _made_by(rows, "table6")


def table9_block(out: Path) -> str:
    rows = load_rows(out, "table9")
    s = summarise("table9", rows).set_index("law")
    cols = (
        ("false_percent", "false switches [% of switches]", 1),
        ("switches_mean", "switches per flight", 2),
        ("delay_ms", "delay after critical onset [ms]", 0),
        ("lead_warning_to_switch_ms", "P warning -> switch [ms]", 0),
        ("lead_warning_to_critical_ms", "P warning -> critical onset [ms]", 0),
        ("max_height_error_m", "max height error [m]", 3),
        ("rmse_m", "RMSE [m]", 3),
        ("missed", "missed critical intervals", 0),
    )
    laws = [law for law in ("switched", "proactive", "attitude") if law in s.index]
    lines = [
        "| metric | " + " | ".join(LAW_NAMES[law] for law in laws) + " | paper |",
        "|---" * (len(laws) + 2) + "|",
    ]
    claims = paper.TABLE9_CLAIMS
    # the false share per flight, over the seeds (flights with no switch have no share)
    share = 100.0 * rows["false_switches"] / rows["switches_up"].where(rows["switches_up"] > 0)
    s["false_percent_std"] = share.groupby(rows["law"]).std()
    for col, label, digits in cols:
        std = "switches_std" if col == "switches_mean" else f"{col}_std"
        ours = [
            _pm(float(s.loc[law, col]), float(s.loc[law, std]), digits)
            if std in s.columns
            else _num(float(s.loc[law, col]), digits)
            for law in laws
        ]
        lines.append(f"| {label} | {' | '.join(ours)} | {claims.get(col, '')} |")
    lines += ["", "± : standard deviation over the seeds (0 where every seed agrees); missed: "
              "the critical intervals of all seeds together."]  # fmt: skip
    for test in _false_switch_tests(rows, laws):
        lines += ["", test]
    return "\n".join(lines) + "\n" + _made_by(rows, "table9")


def _false_switch_tests(rows: pd.DataFrame, laws: list[str]) -> list[str]:
    """Fisher's exact test of false against justified switches, the dual rule against
    each single-threshold rule (the paper claims p < 0.01 without saying which test)."""
    from scipy.stats import fisher_exact

    g = rows.groupby("law")
    out = []
    for other in (law for law in laws if law != "switched"):
        table = [
            [int(g["false_switches"].sum()[law]),
             int(g["switches_up"].sum()[law] - g["false_switches"].sum()[law])]
            for law in ("switched", other)
        ]  # fmt: skip
        p = float(fisher_exact(table).pvalue)
        out.append(
            f"Fisher's exact test, false vs justified switches, switched {table[0]} against "
            f"{LAW_NAMES[other]} {table[1]}: p = {p:.2g}."
        )
    return out


def method_block(out: Path) -> str:
    """What is flown, read from the presets (not from a CSV)."""
    from mavcontract.presets import PRESETS, get_preset

    lines = [
        "| preset | step Ts [s] | RK4 sub-steps per step | motor lag tau [s] | c = k_M/k_f [m] |",
        "|---|---|---|---|---|",
    ]
    for name in PRESETS:
        p = get_preset(name)
        lines.append(
            f"| {name} | {p.sim.ts_s:g} | {p.sim.substeps} | {p.vehicle.motor_tau_s:g}"
            f"{' (none)' if p.vehicle.motor_tau_s == 0 else ''} | {p.vehicle.yaw_coeff_m:g} |"
        )
    made = "\n\n_Made by `sim reproduce report` from `mavcontract/presets.py`._\n"
    return "\n".join(lines) + made


def energy_bound_block(out: Path) -> str:
    """The bound on any energy ratio that needs neither c nor k_f (Eq. 43's power
    per rotor, c f sqrt(f / k_f), grows as f^1.5; nothing flies under hover thrust
    on average for long, nothing over the rotor limit)."""
    from mavcontract.presets import get_preset

    veh = get_preset("paper").vehicle
    hover = veh.hover_thrust_n / 4.0
    bound = (veh.rotor_max_thrust_n / hover) ** 1.5
    lines = [
        f"Full thrust ({veh.rotor_max_thrust_n:g} N per rotor) against hover "
        f"({hover:.2f} N per rotor): at most ({veh.rotor_max_thrust_n:g}/{hover:.2f})^1.5 "
        f"= **{bound:.2f}x** hover power, whatever c and k_f are.",
        "",
        "| path | paper Euler [kJ] | paper proposed [kJ] | ratio | over the bound? |",
        "|---|---|---|---|---|",
    ]
    for traj, laws in paper.TABLE8["energy_kj"].items():
        e, prop = laws[0][0], laws[2][0]
        ratio = e / prop
        lines.append(
            f"| {traj} | {e:.2f} | {prop:.2f} | {ratio:.2f} | {'yes' if ratio > bound else 'no'} |"
        )
    from sim.metrics import hover_power_w

    floor_10s = hover_power_w(veh.hover_thrust_n, veh.yaw_coeff_m, veh.k_f) * 10.0 / 1e3
    proposed_t1 = paper.TABLE8["energy_kj"]["T1"][2][0]
    c_equal = veh.yaw_coeff_m * proposed_t1 / floor_10s
    lines += [
        "",
        f"The hover floor itself scales with c: 10 s of hover is {floor_10s:.2f} kJ with our "
        f"c = {veh.yaw_coeff_m:g} m, and would equal the paper's proposed-method T1 energy "
        f"({proposed_t1:g} kJ) only with c = {c_equal:.4f} m. The ratio above needs no c.",
    ]
    return "\n".join(lines) + "\n\n_Made by `sim reproduce report` from the paper preset._\n"


def atrest_block(out: Path) -> str:
    """T2/T4 RMSE started on the path (table8) and at rest (atrest), beside the paper's,
    and how many times ours from rest the paper's is (below 1: ours is larger)."""
    rest = summarise("atrest", load_rows(out, "atrest")).set_index(["preset", "trajectory", "law"])
    on = summarise("table8", load_rows(out, "table8")).set_index(["preset", "trajectory", "law"])
    lines = [
        "| preset | path | law | RMSE on the path [m] | RMSE from rest [m] | energy from rest [kJ] "
        "| paper RMSE [m] | paper / from rest |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for preset, traj, law in rest.index:
        key = (preset, traj, law)
        theirs = paper.TABLE8["rmse_m"].get(traj)
        idx = ("euler", "geometric", "switched").index(law) if law in LAW_NAMES else -1
        mean_std = theirs[idx] if theirs and 0 <= idx < 3 else None
        ref = "-" if mean_std is None else f"{mean_std[0]:.2f} ± {mean_std[1]:.2f}"
        ratio = "-" if mean_std is None else f"{mean_std[0] / rest.loc[key, 'rmse_m_mean']:.2f}"
        on_path = (
            _pm(on.loc[key, "rmse_m_mean"], on.loc[key, "rmse_m_std"], 3) if key in on.index
            else "-"
        )  # fmt: skip
        lines.append(
            f"| {preset} | {traj} | {LAW_NAMES.get(law, law)} | {on_path} | "
            f"{_pm(rest.loc[key, 'rmse_m_mean'], rest.loc[key, 'rmse_m_std'], 3)} | "
            f"{_pm(rest.loc[key, 'energy_kj_mean'], rest.loc[key, 'energy_kj_std'], 2)} | {ref} | "
            f"{ratio} |"
        )
    return "\n".join(lines) + "\n" + _made_by(load_rows(out, "atrest"), "atrest")


def brake_psi_block(out: Path) -> str:
    """What each rule's first switch on BRAKE sees (true state): body rates and tilt."""
    rows = load_rows(out, "table9")
    lines = [
        "| rule | first switch [s] | roll rate p [rad/s] | pitch rate q [rad/s] "
        "| yaw rate r [rad/s] | tilt [deg] |",
        "|---|---|---|---|---|---|",
    ]
    cols = ("first_switch_s", "switch_p_rad_s", "switch_q_rad_s", "switch_r_rad_s",
            "switch_tilt_deg")  # fmt: skip
    for law, g in rows.groupby("law", sort=False):
        seed0 = g[g["seed"] == 0].iloc[0]
        cells = [f"{float(seed0[c]):.2f} ({g[c].mean():.2f} ± {g[c].std():.2f})" for c in cols]
        lines.append(f"| {LAW_NAMES.get(str(law), law)} | {' | '.join(cells)} |")
    return (
        "\n".join(lines)
        + "\n\nSeed 0, and in brackets mean ± std over the seeds."
        + _made_by(rows, "table9")
    )


def table7_block(out: Path) -> str:
    """Table 7's figures of the printed paths, computed from them (no flight)."""
    import numpy as np

    from mavcontract.trajectory import make_trajectory

    def kin(name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        tr = make_trajectory(name)
        g = tr.grid(np.arange(0.0, tr.duration_s, 1e-3))
        return g.x_dot, g.x_ddot, g.x_dddot

    def curvature(name: str) -> np.ndarray:
        v, a, _ = kin(name)
        speed = np.linalg.norm(v, axis=1)
        return np.linalg.norm(np.cross(v, a), axis=1) / np.maximum(speed, 1e-9) ** 3

    ours = {
        ("T1", "kappa_max_1_m"): ("max curvature on the turn (5-10 s) [1/m]",
                                  float(curvature("T1")[5000:].max())),
        ("T2", "jerk_max_m_s3"): ("max jerk |d^3x/dt^3| [m/s^3]",
                                  float(np.linalg.norm(kin("T2")[2], axis=1).max())),
        ("T4", "kappa_avg_1_m"): ("mean curvature [1/m]", float(curvature("T4").mean())),
    }  # fmt: skip
    lines = ["| path | quantity | paper (Table 7) | printed path |", "|---|---|---|---|"]
    for key, (label, value) in ours.items():
        lines.append(f"| {key[0]} | {label} | {paper.TABLE7[key]:g} | {value:.2f} |")
    return (
        "\n".join(lines) + "\n\n_Made by `sim reproduce report` from "
        "`mavcontract/trajectory` (1 ms samples over each path's duration)._\n"
    )


def figure6_block(out: Path) -> str:
    """When Psi first reaches the medium (0.4) and high (0.6) tiers, switched law."""
    rows = load_rows(out, "table8")
    rows = rows[(rows["law"] == "switched") & rows["trajectory"].isin(["T3", "T3F", "T1F"])]
    lines = [
        "| preset | path | Psi >= 0.4 at [s] | Psi >= 0.6 at [s] |",
        "|---|---|---|---|",
        f"| paper (Figure 6, T3) | | {paper.FIGURE6_PSI['psi_medium_s']:g} | "
        f"{paper.FIGURE6_PSI['psi_high_s']:g} |",
    ]
    for (preset, traj), g in rows.groupby(["preset", "trajectory"], sort=False):
        cells = [_pm(g[c].mean(), g[c].std(), 2) for c in ("psi_medium_s", "psi_high_s")]
        lines.append(f"| {preset} | {traj} | {' | '.join(cells)} |")
    return "\n".join(lines) + "\n" + _made_by(load_rows(out, "table8"), "table8")


#: block name -> how to render it from an output directory
def calibration_path_block(out: Path) -> str:
    """What the paper's printed P_th calibration path (Sec. 4.1) demands (no flight)."""
    import math

    from mavcontract.presets import get_preset

    veh = get_preset("paper").vehicle
    omega = 0.8 * math.pi  # rad/s, the manoeuvre's sin/cos argument rate
    radius = 5.0  # m
    start_straight_end = (5.0, 0.0, 5.0)  # x(5 s) of the straight segment
    start_manoeuvre = (5.0 + 5.0 * math.sin(0.0), 5.0 * math.cos(0.0), 5.0)
    jump = math.dist(start_straight_end, start_manoeuvre)
    speed = math.hypot(radius * omega, 2.0)
    centripetal = radius * omega**2
    g = veh.gravity_m_s2
    lateral_max = math.sqrt((veh.max_total_thrust_n / veh.mass_kg) ** 2 - g**2)
    lines = [
        "| figure | value |",
        "|---|---|",
        f"| position jump at 5 s (straight end -> manoeuvre start) | {jump:.1f} m |",
        f"| manoeuvre speed (circle r = {radius:g} m at {omega:.2f} rad/s, climbing 2 m/s) "
        f"| {speed:.1f} m/s |",
        f"| manoeuvre centripetal acceleration r w^2 | {centripetal:.1f} m/s^2 |",
        f"| largest level acceleration the thrust allows, sqrt((F_max/m)^2 - g^2) "
        f"| {lateral_max:.1f} m/s^2 |",
    ]
    return "\n".join(lines) + "\n\n_Made by `sim reproduce report` from Sec. 4.1's formulas._\n"


def step_cost_block(out: Path) -> str:
    """The pure laws' cost per call and their ratio, from ``out/step_cost.json``
    (``benchmarks/step_cost.py --laws-only --save``), beside the paper's CPU ratios."""
    record = json.loads((out / "step_cost.json").read_text())
    theirs = paper.TABLE8["cpu_ms"]
    low = min(g[0] / e[0] for e, g, _ in theirs.values())
    high = max(g[0] / e[0] for e, g, _ in theirs.values())
    lines = [
        "| run | Euler [us/call] | geometric [us/call] | geometric / Euler, median (quartiles) "
        "| supervisor [us/call] | supervisor / Euler |",
        "|---|---|---|---|---|---|",
    ]
    for i, r in enumerate(record["runs"], 1):
        lines.append(
            f"| {i} | {r['euler_us']:.2f} | {r['geometric_us']:.2f} | "
            f"**{r['ratio_median']:.2f}x** ({r['ratio_q1']:.2f}-{r['ratio_q3']:.2f}x) | "
            f"{r['supervisor_us']:.2f} | {r['supervisor_ratio_median']:.2f}x |"
        )
    lines.append(f"| paper (Table 8 CPU, geometric / Euler) | | | {low:.2f}-{high:.2f}x | | |")
    return (
        "\n".join(lines)
        + f"\n\n{record['pairs']} interleaved timings of {record['calls_per_timing']} calls "
        "each per run (Euler, geometric, supervisor, the order rotating), on the thread's CPU "
        "clock; one state and reference (T2 at 3 s, paper preset).\n\n"
        f"_Made by `{record['command']}` (commit {record['commit']}, {record['date']}, "
        f"{record['cpus']} CPUs, load average {record['load_average_1min']:g})._\n"
    )


BLOCKS: dict[str, Callable[[Path], str]] = {
    "method": method_block,
    "table7": table7_block,
    "figure6": figure6_block,
    "energy-bound": energy_bound_block,
    "table8-paper": lambda out: table8_block(out, "paper"),
    "table8-tuned": lambda out: table8_block(out, "tuned"),
    "table6": table6_block,
    "table9": table9_block,
    "atrest": atrest_block,
    "brake-psi": brake_psi_block,
    "calibration-path": calibration_path_block,
    "power": lambda out: _power().power_block(out),
    "step-cost": step_cost_block,
    "claims": lambda out: _claims().claims_block(out),
    "sweep": lambda out: _sweep().sweep_block(out),
    "sensitivity": lambda out: _sweep().sensitivity_block(out),
}


def _sweep() -> Any:
    from sim.reproduce import sweep

    return sweep


def _claims() -> Any:
    from sim.reproduce import claims

    return claims


def _power() -> Any:
    from sim.reproduce import power

    return power


_BLOCK = re.compile(r"(<!-- generated: ([\w-]+) -->\n)(.*?)(<!-- end: \2 -->)", re.DOTALL)


def render(name: str, out: Path) -> str:
    """Block ``name`` made from the results in ``out`` (``FileNotFoundError`` if one it
    reads is missing, :class:`ResultsError` if one cannot be read as a result)."""
    return from_results(f"the {name!r} block cannot be made", out, lambda: BLOCKS[name](out))


def refresh(report: Path, out: Path, names: tuple[str, ...] | None = None) -> int:
    """Rewrite every generated block of ``report`` (or only those in ``names``) from
    ``out``; return how many."""
    text = report.read_text()
    count = 0

    def fill(match: re.Match[str]) -> str:
        nonlocal count
        name = match.group(2)
        if name not in BLOCKS or (names is not None and name not in names):
            return match.group(0)
        count += 1
        return f"{match.group(1)}{render(name, out)}{match.group(4)}"

    new = _BLOCK.sub(fill, text)
    tmp = report.with_name(report.name + ".tmp")
    tmp.write_text(new)
    tmp.replace(report)
    return count
