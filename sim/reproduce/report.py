"""REPRODUCTION.md's generated blocks, refreshed in place from the campaign CSVs.

The report is prose we write plus tables this module writes. Each table lives
between ``<!-- generated: NAME -->`` and ``<!-- end: NAME -->``; :func:`refresh`
rewrites only those blocks, so the prose around them is kept as written.
Every block ends with the command that made it and the commit it ran at.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from pathlib import Path

import pandas as pd

from sim.reproduce import paper
from sim.reproduce.store import load_rows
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
    default = ["paper", "tuned"] if table == "table8" else ["paper"]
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
        "| path | metric | Euler PD | geometric | switched | paper (E / G / proposed) |",
        "|---|---|---|---|---|---|",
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
            ref = " / ".join(f"{m:g}" for m, _ in theirs) if theirs else "-"
            lines.append(f"| {traj} | {label} | {' | '.join(ours)} | {ref} |")
        floor = s.xs(traj, level="trajectory")["hover_floor_kj"].mean()
        done = int(s.xs(traj, level="trajectory")["completed"].sum())
        total = int(s.xs(traj, level="trajectory")["flights"].sum())
        strikes = [
            int(_cell(s, (traj, law), "ground_strikes")) if (traj, law) in s.index else 0
            for law in laws
        ]
        lines.append(
            f"| {traj} | flights that hit the ground | {' | '.join(map(str, strikes))} | - |"
        )
        lines.append(f"| {traj} | hover floor [kJ]; completed | {floor:.2f} | | | {done}/{total} |")
    return "\n".join(lines) + "\n" + _made_by(rows, "table8")


def table6_block(out: Path) -> str:
    rows = load_rows(out, "table6")
    s = summarise("table6", rows)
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
        lines.append(
            f"| {r['p_th']:.2f} | {LAW_NAMES[r['law']]} | {_num(r['false_per_min'], 2)} | "
            f"{_num(r['delay_ms'], 0)} | {int(r['missed'])} | {_num(r['score'], 2)} | {ref} |"
        )
    return "\n".join(lines) + "\n" + _made_by(rows, "table6")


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
    for col, label, digits in cols:
        ours = [_num(float(s.loc[law, col]), digits) for law in laws]
        lines.append(f"| {label} | {' | '.join(ours)} | {claims.get(col, '')} |")
    return "\n".join(lines) + "\n" + _made_by(rows, "table9")


#: block name -> how to render it from an output directory
BLOCKS: dict[str, Callable[[Path], str]] = {
    "table8-paper": lambda out: table8_block(out, "paper"),
    "table8-tuned": lambda out: table8_block(out, "tuned"),
    "table6": table6_block,
    "table9": table9_block,
}

_BLOCK = re.compile(r"(<!-- generated: ([\w-]+) -->\n)(.*?)(<!-- end: \2 -->)", re.DOTALL)


def render(name: str, out: Path) -> str:
    return BLOCKS[name](out)


def refresh(report: Path, out: Path) -> int:
    """Rewrite every generated block of ``report`` from ``out``; return how many."""
    text = report.read_text()
    count = 0

    def fill(match: re.Match[str]) -> str:
        nonlocal count
        name = match.group(2)
        if name not in BLOCKS:
            return match.group(0)
        count += 1
        return f"{match.group(1)}{render(name, out)}{match.group(4)}"

    new = _BLOCK.sub(fill, text)
    tmp = report.with_name(report.name + ".tmp")
    tmp.write_text(new)
    tmp.replace(report)
    return count
