"""REPRODUCTION.md's "Claims, one by one" table, from the committed results.

Each row sets one of the paper's claims beside what our campaigns measured
(Table 8, 6 and 9, the power flights, the step-cost runs) and whether it holds.
The numbers are read from the CSVs and JSON under ``out``; the P maxima are
computed from the references alone, as the supervisor computes P.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from autopilot.supervisor import ProactiveIndex
from mavcontract.presets import get_preset
from mavcontract.trajectory import make_trajectory
from sim.reproduce import paper
from sim.reproduce.power import THRESHOLDS, endurance_min, hover_endurance_min, rate_column
from sim.reproduce.store import load_rows
from sim.reproduce.tables import summarise

__all__ = ["claims_block", "max_p"]


def max_p(name: str) -> float:
    """The largest proactive index P along trajectory ``name`` (paper preset)."""
    prm = get_preset("paper")
    traj = make_trajectory(name)
    index = ProactiveIndex(prm.supervisor, prm.sim.ts_s, prm.vehicle.gravity_m_s2)
    steps = int(round(traj.duration_s / prm.sim.ts_s))
    return max(index.update(traj.sample(k * prm.sim.ts_s).x) for k in range(steps))


def _means(out: Path) -> pd.DataFrame:
    """Table 8's per-flight means by (trajectory, law), paper preset."""
    rows = load_rows(out, "table8")
    rows = rows[rows["preset"] == "paper"]
    cols = ["rmse_m", "energy_kj", "hover_floor_kj", "switches", "lead_warning_to_switch_ms",
            "cpu_ms"]  # fmt: skip
    return rows.groupby(["trajectory", "law"])[cols].mean()


def _accuracy_rows(m: pd.DataFrame) -> list[tuple[str, str, str]]:
    e, g, s = (m.xs(law, level="law") for law in ("euler", "geometric", "switched"))
    same = all(s.loc[p, "rmse_m"] == e.loc[p, "rmse_m"] for p in ("T2", "T4"))
    best = all(g.loc[p, "rmse_m"] < min(e.loc[p, "rmse_m"], s.loc[p, "rmse_m"])
               for p in ("T2", "T4"))  # fmt: skip
    t1f = s.loc["T1F", "rmse_m"] / g.loc["T1F", "rmse_m"]
    beats = any(s.loc[p, "rmse_m"] < g.loc[p, "rmse_m"] for p in ("T2", "T4", "T1F"))
    energy = m.loc[(["T2", "T4"], slice(None)), "energy_kj"]
    spread = max(
        100.0 * (energy.xs(p).max() - energy.xs(p).min()) / energy.xs(p).min() for p in ("T2", "T4")
    )
    cheapest = str(m.xs("T1F", level="trajectory")["energy_kj"].idxmin())
    theirs = [paper.TABLE8["energy_kj"][p][i][0] for p in ("T1", "T2", "T3", "T4") for i in (1, 2)]
    floor = min(float(m.xs(p, level="trajectory")["hover_floor_kj"].min())
                for p in ("T1", "T2", "T3", "T4"))  # fmt: skip
    under = max(theirs) < floor
    return [
        (
            "-19.5 % RMSE vs geometric (Table 8)",
            f"T2/T4: switched {'=' if same else '!='} Euler, geometric "
            f"{'is best' if best else 'is not best'}; T1F: switched {t1f:.1f}x geometric's RMSE",
            "yes" if beats else "no",
        ),
        (
            "-45.9 % energy vs geometric",
            f"all laws within {spread:.2f} % on T2/T4; on T1F {cheapest} is cheapest; the "
            f"paper's geometric and proposed energies ({min(theirs):.2f}-{max(theirs):.2f} kJ) "
            f"are under our hover floor ({floor:.2f} kJ or more)",
            "no (impossible as printed)" if under else "no",
        ),
    ]


def _cpu_row(m: pd.DataFrame, out: Path) -> tuple[str, str, str]:
    switches = int(m.loc[(["T2", "T4"], "switched"), "switches"].max())
    runs = json.loads((out / "step_cost.json").read_text())["runs"]
    ratios = [r["ratio_median"] for r in runs]
    cpu = m["cpu_ms"].unstack()  # per flight: the controller's compiled work, supervisor included
    saved = {p: 100.0 * (1.0 - cpu.loc[p, "switched"] / cpu.loc[p, "geometric"])
             for p in ("T1", "T2", "T3", "T4")}  # fmt: skip

    def span(a: str, b: str) -> str:
        return f"-{min(saved[a], saved[b]):.0f} to -{max(saved[a], saved[b]):.0f} %"

    return (
        "-28 % CPU vs geometric",
        f"per flight {span('T2', 'T4')} on T2/T4, where the switched law flies Euler "
        f"throughout ({switches} switches), {span('T1', 'T3')} on T1/T3; the laws alone: "
        f"geometric {min(ratios):.2f}-{max(ratios):.2f}x Euler",
        "yes, and more: it seldom runs the costly law"
        if min(saved.values()) >= 28.0
        else "in part",
    )


def _switching_rows(m: pd.DataFrame, out: Path) -> list[tuple[str, str, str]]:
    t4 = float(m.loc[("T4", "switched"), "switches"])
    p_max = max(max_p("T2"), max_p("T4"))
    t9 = summarise("table9", load_rows(out, "table9")).set_index("law")
    lead = m.xs("switched", level="law")["lead_warning_to_switch_ms"]
    warn = (f"{t9.loc['switched', 'lead_warning_to_switch_ms']:.0f} ms on BRAKE, "
            f"{lead['T1']:.0f} ms on T1, {lead['T1F']:.0f} ms on T1F")  # fmt: skip
    if lead["T1F"] == 0.0:
        warn += " (P is the last index to cross there)"
    critical = float(t9.loc["switched", "lead_warning_to_critical_ms"])
    false = {law: float(t9.loc[law, "false_percent"]) for law in ("switched", "proactive",
                                                                  "attitude")}  # fmt: skip
    single = [("proactive-only", false["proactive"]), ("attitude-only", false["attitude"])]
    holds = ", ".join(f"{'yes' if v > 12.0 else 'no'} for {name}" for name, v in single)
    return [
        ("2.3 +- 0.5 switches on T4", f"{t4:g} (P at most {p_max:.3f} on T2 and T4)",
         "yes" if abs(t4 - 2.3) <= 0.5 else "no"),
        ("warning ~200 ms before the switch", warn,
         "yes" if abs(t9.loc["switched", "lead_warning_to_switch_ms"] - 200.0) <= 50.0 else "no"),
        ("warning 1.2 s before the critical state", f"{critical:.0f} ms on BRAKE",
         "yes" if abs(critical - 1200.0) <= 200.0 else "no"),
        ("dual-threshold false switching < 2.1 %, single > 12 %",
         f"dual {false['switched']:.0f} %, proactive-only {false['proactive']:.0f} %, "
         f"attitude-only {false['attitude']:.0f} %",
         holds if false["switched"] < 2.1 else "no"),
    ]  # fmt: skip


def _power_rows(out: Path) -> list[tuple[str, str, str]]:
    rows = pd.read_csv(out / "power.csv")
    by = rows.groupby(["trajectory", "law"])
    power = by["power_w"].mean()
    minutes = power.map(endurance_min)
    paths = rows["trajectory"].unique()
    gap = max(abs(minutes[(p, "switched")] - minutes[(p, "geometric")]) for p in paths)
    gain = max(minutes[(p, "switched")] / minutes[(p, "geometric")] for p in paths)
    (before, after) = paper.ENDURANCE_MIN
    rate = by[rate_column(THRESHOLDS[0])].mean()

    def pair(law: str, paths: tuple[str, str]) -> float:
        return float(np.mean([rate[(p, law)] for p in paths]))

    gentle, turns = ("T2", "T4"), ("T1F", "T3F")
    fewer = pair("switched", turns) < pair("geometric", turns)
    saves = all(power[(p, "switched")] < power[(p, "geometric")] for p in turns)
    return [
        ("endurance 29 -> 42 min (Sec. 5)",
         f"switched within {gap:.2f} min of geometric on every path (our pack: "
         f"{hover_endurance_min()[1]:.1f} min in hover)",
         "yes" if gain >= after / before else "no"),
        ("motor adjustments 50 Hz (geometric) -> 18-22 Hz",
         f"{100 * THRESHOLDS[0]:g} % threshold: geometric {pair('geometric', gentle):.0f} Hz "
         f"(T2/T4), {pair('geometric', turns):.0f} Hz (T1F/T3F); switched "
         f"{pair('switched', gentle):.0f} "
         f"and {pair('switched', turns):.0f} Hz",
         ("direction yes" if fewer else "direction no")
         + ("" if saves else ", with no energy gain")),
    ]  # fmt: skip


def _threshold_row(out: Path) -> tuple[str, str, str]:
    t6 = summarise("table6", load_rows(out, "table6"))
    dual = t6[t6["law"] == "switched"].sort_values("p_th")
    clean = dual[(dual["false_per_min"] == 0.0) & (dual["missed"] == 0)]
    best = dual[dual["score"] >= dual["score"].max() - 0.005]["p_th"]
    at = float(dual.loc[np.isclose(dual["p_th"], 0.65), "score"].iloc[0])
    return (
        "P_th = 0.65 is optimal (Table 6)",
        f"dual rule on BRAKE: no false switch and none missed for every P_th in "
        f"{clean['p_th'].min():.2f}-{clean['p_th'].max():.2f} (delay {clean['delay_ms'].min():.0f}"
        f" to {clean['delay_ms'].max():.0f} ms); S {at:.2f} at 0.65, highest "
        f"({dual['score'].max():.2f}) at {best.min():.2f}-{best.max():.2f}",
        "yes" if at >= dual["score"].max() - 0.005 else "no",
    )


def claims_block(out: Path) -> str:
    """The table: the paper's claim, ours, whether it holds."""
    m = _means(out)
    rows = [
        *_accuracy_rows(m),
        _cpu_row(m, out),
        *_switching_rows(m, out),
        *_power_rows(out),
        _threshold_row(out),
        ("energy gap and accuracy from switching late",
         "T1F: switching once, after the turn begins, costs accuracy", "no"),
    ]  # fmt: skip
    lines = ["| paper's claim | ours | holds? |", "|---|---|---|"]
    lines += [f"| {claim} | {ours} | {holds} |" for claim, ours, holds in rows]
    return (
        "\n".join(lines)
        + "\n\n_Made by `sim reproduce report` from Tables 6, 8 (paper preset) and 9, "
        "`power.csv` and `step_cost.json` in `docs/reproduction/`._\n"
    )
