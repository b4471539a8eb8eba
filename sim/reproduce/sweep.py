"""Where switching pays, if anywhere: the aggressiveness sweep and the sensitivity run.

**Sweep** (``sweep.csv``): T1F, the figure-eight T4 and BRAKE, each flown at the
speed scale s (:mod:`sim.reproduce.scaled`) at which its worst instant demands a
fraction ``level`` of the airframe's maximum thrust (:data:`LEVELS`, from
gentle, just over hover, to past the limit), by every law and rule of
:data:`CONFIGS` (the fixed laws, the three switching rules, and the dual and
proactive rules with the look-ahead proactive layer of :data:`LOOKAHEAD_S`).
Per configuration: RMSE, energy, CPU, ground strikes, switches.

**Sensitivity** (``sensitivity.csv``): BRAKE with Table 9's measurement noise,
one parameter varied at a time around the preset (P_th, the hysteresis
fraction, the noise burst's sigma as a multiple of Table 9's), for the dual,
proactive-only and look-ahead dual rules: false-switch rate and response delay
(:mod:`sim.reproduce.definitions`).

A configuration *beats both pure laws* on a path when its mean RMSE is below
both fixed laws' and its mean energy is below both fixed laws' too.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from mavcontract.presets import get_preset
from sim.reproduce.campaign import FlightSpec
from sim.reproduce.scaled import speed_for_ratio

__all__ = [
    "CONFIGS",
    "FAMILIES",
    "LEVELS",
    "LOOKAHEAD_S",
    "beats_both",
    "config_name",
    "pareto_front",
    "sensitivity_specs",
    "summarise_sensitivity",
    "summarise_sweep",
    "sweep_specs",
]

FAMILIES = ("T1F", "T4", "BRAKE")
#: peak demanded thrust / maximum thrust (hover alone is m g / f_max = 0.47)
LEVELS = (0.55, 0.7, 0.85, 1.0, 1.15)
LOOKAHEAD_S = 0.5  # ours: a little over the jerk window (N_w Ts = 0.2 s) plus its lag
PURE = ("euler", "geometric")
#: (law, look-ahead [s]) flown at every point of the sweep
CONFIGS: tuple[tuple[str, float], ...] = (
    ("euler", 0.0),
    ("geometric", 0.0),
    ("switched", 0.0),
    ("proactive", 0.0),
    ("attitude", 0.0),
    ("switched", LOOKAHEAD_S),
    ("proactive", LOOKAHEAD_S),
)
#: the sensitivity run: parameter -> values (the preset's value is flown once, shared)
SENSITIVITY: dict[str, tuple[float, ...]] = {
    "p_th": (0.4, 0.5, 0.65, 0.8, 0.9),
    "hysteresis": (0.5, 0.65, 0.8, 0.95),
    "burst_scale": (0.0, 1.0, 2.0, 4.0),
}
SENSITIVITY_CONFIGS: tuple[tuple[str, float], ...] = (
    ("switched", 0.0),
    ("proactive", 0.0),
    ("switched", LOOKAHEAD_S),
)


def config_name(law: str, lookahead_s: float) -> str:
    """``switched``, or ``switched+ahead0.5s`` for the look-ahead variant."""
    return law if not lookahead_s else f"{law}+ahead{lookahead_s:g}s"


def sweep_specs(
    seeds: int,
    preset: str = "paper",
    estimator: str = "ekf",
    families: Sequence[str] = FAMILIES,
    levels: Sequence[float] = LEVELS,
    configs: Sequence[tuple[str, float]] = CONFIGS,
) -> list[FlightSpec]:
    """Every (family, level, configuration, seed) flight of the sweep."""
    vehicle = get_preset(preset).vehicle
    out = []
    for family in families:
        for level in levels:
            s = round(speed_for_ratio(family, level, vehicle), 4)
            for law, ahead in configs:
                for seed in range(seeds):
                    out.append(FlightSpec("sweep", family, law, preset, estimator, seed,
                                          speed_scale=s, lookahead_s=ahead))  # fmt: skip
    return out


def sensitivity_specs(
    seeds: int,
    preset: str = "paper",
    estimator: str = "ekf",
    grid: dict[str, tuple[float, ...]] | None = None,
    configs: Sequence[tuple[str, float]] = SENSITIVITY_CONFIGS,
) -> list[FlightSpec]:
    """BRAKE with Table 9's noise, one parameter of ``grid`` varied at a time."""
    sup = get_preset(preset).supervisor
    nominal = {"p_th": sup.p_th, "hysteresis": sup.hysteresis, "burst_scale": 1.0}
    points = {tuple(nominal.items())}
    for name, values in (grid or SENSITIVITY).items():
        for v in values:
            points.add(tuple({**nominal, name: v}.items()))
    out = []
    for point in sorted(points):
        kw = dict(point)
        for law, ahead in configs:
            for seed in range(seeds):
                out.append(FlightSpec("sensitivity", "BRAKE", law, preset, estimator, seed,
                                      p_th=kw["p_th"], measurement_noise=True,
                                      lookahead_s=ahead, hysteresis=kw["hysteresis"],
                                      burst_scale=kw["burst_scale"]))  # fmt: skip
    return out


def _with_config(rows: pd.DataFrame) -> pd.DataFrame:
    rows = rows.copy()
    rows["demand_level"] = rows["demand_ratio"].round(2)
    rows["config"] = [config_name(law, a) for law, a in zip(rows["law"], rows["lookahead_s"],
                                                             strict=True)]  # fmt: skip
    return rows


def summarise_sweep(rows: pd.DataFrame) -> pd.DataFrame:
    """One line per (family, level, configuration): means and spreads over seeds."""
    rows = _with_config(rows)
    g = rows.groupby(["base_trajectory", "demand_level", "config"], sort=False)
    out = pd.DataFrame(
        {
            "speed_scale": g["speed_scale"].first(),
            "demand_ratio": g["demand_ratio"].first(),
            "rmse_m_mean": g["rmse_m"].mean(),
            "rmse_m_std": g["rmse_m"].std(),
            "energy_kj_mean": g["energy_kj"].mean(),
            "energy_kj_std": g["energy_kj"].std(),
            "hover_floor_kj": g["hover_floor_kj"].mean(),
            "cpu_ms_median": g["cpu_ms"].median(),
            "switches_mean": g["switches"].mean(),
            "ground_strikes": g["ground_strike_s"].apply(lambda s: int(s.notna().sum())),
            "completed": g["exit_status"].apply(lambda s: int((s == "complete").sum())),
            "flights": g.size(),
        }
    )
    return out.reset_index()


def pareto_front(points: pd.DataFrame) -> list[str]:
    """Configurations of one path not dominated on (mean RMSE, mean energy): no other
    is at least as good on both and better on one."""
    front = []
    r, e = points["rmse_m_mean"].to_numpy(), points["energy_kj_mean"].to_numpy()
    for i, name in enumerate(points["config"]):
        dominated = ((r <= r[i]) & (e <= e[i]) & ((r < r[i]) | (e < e[i]))).any()
        if not dominated:
            front.append(str(name))
    return front


def beats_both(points: pd.DataFrame) -> list[str]:
    """Configurations of one path whose mean RMSE and mean energy are both below both
    fixed laws' (a flight that hit the ground counts as not beating anything)."""
    pts = points.set_index("config")
    if not all(p in pts.index for p in PURE):
        return []
    r_best = min(pts.loc[p, "rmse_m_mean"] for p in PURE)
    e_best = min(pts.loc[p, "energy_kj_mean"] for p in PURE)
    return [
        str(c)
        for c, row in pts.iterrows()
        if c not in PURE
        and row["rmse_m_mean"] < r_best
        and row["energy_kj_mean"] < e_best
        and row["ground_strikes"] == 0
    ]


def paired_wins(rows: pd.DataFrame, family: str, level: float, config: str) -> tuple[int, int]:
    """Seeds (of those flown) in which ``config`` beats both pure laws of the *same* seed
    on RMSE and on energy, and how many seeds there are."""
    rows = _with_config(rows)
    part = rows[(rows["base_trajectory"] == family) & np.isclose(rows["demand_level"], level)]
    by = part.set_index(["config", "seed"])
    seeds = sorted(set(part["seed"]))
    wins = 0
    for seed in seeds:
        r = by.loc[(config, seed)]
        pure = [by.loc[(p, seed)] for p in PURE]
        if r["rmse_m"] < min(p["rmse_m"] for p in pure) and r["energy_kj"] < min(
            p["energy_kj"] for p in pure
        ):
            wins += 1
    return wins, len(seeds)


def made_by(rows: pd.DataFrame) -> str:
    """The command that made a sweep CSV (flags only where not the default)."""
    flags = f" --seeds {rows['seed'].nunique()}"
    if set(rows["preset"]) != {"paper"}:
        flags += "".join(f" --preset {p}" for p in sorted(set(rows["preset"])))
    if "base_trajectory" in rows and rows["table"].iloc[0] == "sweep":
        fams = list(dict.fromkeys(rows["base_trajectory"]))
        levels = sorted(set(rows["demand_ratio"].round(2)))
        if fams != list(FAMILIES):
            flags += "".join(f" --family {f}" for f in fams)
        if levels != list(LEVELS):
            flags += "".join(f" --level {lv:g}" for lv in levels)
    commit = ", ".join(sorted(set(rows["git_commit"].astype(str))))
    return f"\n_Made by `sim reproduce sweep{flags}` ({len(rows)} flights, commit {commit})._\n"


def summarise_sensitivity(rows: pd.DataFrame) -> pd.DataFrame:
    """Per varied parameter, value and rule: false switches per minute and in % of
    switches, mean delay, missed critical intervals (the other two at the preset's)."""
    rows = _with_config(rows)
    sup = get_preset(str(rows["preset"].iloc[0])).supervisor
    nominal = {"p_th": sup.p_th, "hysteresis": sup.hysteresis, "burst_scale": 1.0}
    parts = []
    for name in SENSITIVITY:
        others = [k for k in nominal if k != name]
        sel = np.logical_and.reduce([np.isclose(rows[k], nominal[k]) for k in others])
        g = rows[sel].groupby([name, "config"], sort=True)
        part = pd.DataFrame(
            {
                "false_per_min": g["false_switches"].sum() / (g["duration_s"].sum() / 60.0),
                "false_percent": 100.0
                * g["false_switches"].sum()
                / g["switches_up"].sum().replace(0, math.nan),
                "delay_ms": g["delay_ms"].mean(),
                "delay_ms_std": g["delay_ms"].std(),
                "missed": g["missed"].sum(),
                "rmse_m": g["rmse_m"].mean(),
                "flights": g.size(),
            }
        ).reset_index()
        part = part.rename(columns={name: "value"})
        part.insert(0, "parameter", name)
        parts.append(part)
    return pd.concat(parts, ignore_index=True)


# -- figures -----------------------------------------------------------------------------


def draw_sweep(out: Path) -> list[Path]:
    """The sweep's and the sensitivity run's figures under ``out/figures``."""
    from sim.reproduce.store import load_rows

    paths = []
    s = summarise_sweep(load_rows(out, "sweep"))
    paths += [_fig_metric(s, out, m, lab, f) for m, lab, f in _METRICS]
    paths.append(_fig_pareto(s, out))
    with contextlib.suppress(FileNotFoundError):  # the sweep may be flown without it
        paths.append(_fig_sensitivity(summarise_sensitivity(load_rows(out, "sensitivity")), out))
    return paths


_METRICS = (
    ("rmse_m_mean", "position RMSE [m]", "fig_sweep_rmse.png"),
    ("energy_ratio", "energy / hover floor [-]", "fig_sweep_energy.png"),
    ("switches_mean", "switches per flight", "fig_sweep_switches.png"),
    ("ground_strikes", "flights that hit the ground", "fig_sweep_ground.png"),
    ("cpu_ms_median", "controller CPU per flight [ms] (median)", "fig_sweep_cpu.png"),
)


def _style(config: str) -> dict[str, object]:
    from sim.reproduce.figures import COLOURS

    law = config.split("+")[0]
    return {"color": COLOURS.get(law, "k"), "ls": "--" if "+ahead" in config else "-",
            "marker": "o" if "+ahead" not in config else "s"}  # fmt: skip


def _fig_metric(s: pd.DataFrame, out: Path, metric: str, label: str, name: str) -> Path:
    import matplotlib.pyplot as plt

    from sim.reproduce.figures import _save

    s = s.assign(energy_ratio=s["energy_kj_mean"] / s["hover_floor_kj"])
    families = list(dict.fromkeys(s["base_trajectory"]))
    fig, axes = plt.subplots(1, len(families), figsize=(4.2 * len(families), 3.4), squeeze=False)
    for ax, fam in zip(axes[0], families, strict=True):
        part = s[s["base_trajectory"] == fam]
        for config, g in part.groupby("config", sort=False):
            ax.plot(g["demand_ratio"], g[metric], label=str(config), ms=4, **_style(str(config)))
        ax.axvline(1.0, color="0.3", lw=0.8, ls=":")
        ax.set_title(f"{fam} scaled in speed")
        ax.set_xlabel("peak demanded thrust / maximum thrust")
        ax.set_ylabel(label)
        if metric == "rmse_m_mean":
            _plain_log(ax, "y")
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / "figures" / name)


def _plain_log(ax: Any, which: str) -> None:
    """A log scale on axis ``which`` labelled 0.1, 0.2, 0.5, 1, 2 ... (no crowded minors)."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    (ax.set_xscale if which == "x" else ax.set_yscale)("log")
    axis = ax.xaxis if which == "x" else ax.yaxis
    axis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_formatter(NullFormatter())


def _fig_pareto(s: pd.DataFrame, out: Path) -> Path:
    import matplotlib.pyplot as plt

    from sim.reproduce.figures import _save

    families = list(dict.fromkeys(s["base_trajectory"]))
    levels = sorted(set(s["demand_level"]))
    fig, axes = plt.subplots(len(families), len(levels), figsize=(2.6 * len(levels),
                             2.5 * len(families)), squeeze=False)  # fmt: skip
    for i, fam in enumerate(families):
        for j, level in enumerate(levels):
            ax = axes[i][j]
            pts = s[(s["base_trajectory"] == fam) & (s["demand_level"] == level)]
            front = set(pareto_front(pts))
            wins = set(beats_both(pts))
            for _, p in pts.iterrows():
                st = _style(str(p["config"]))
                ax.scatter(p["rmse_m_mean"], p["energy_kj_mean"], color=st["color"],
                           marker=str(st["marker"]), s=40 if p["config"] in front else 14,
                           edgecolors="k" if p["config"] in wins else "none",
                           label=str(p["config"]))  # fmt: skip
            fr = pts[pts["config"].isin(front)].sort_values("rmse_m_mean")
            ax.plot(fr["rmse_m_mean"], fr["energy_kj_mean"], color="0.5", lw=0.8)
            _plain_log(ax, "x")
            ax.set_title(f"{fam}, demand {level:.2f}", fontsize=8)
            if i == len(families) - 1:
                ax.set_xlabel("RMSE [m]")
            if j == 0:
                ax.set_ylabel("energy [kJ]")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="upper center", ncol=len(labels), fontsize=7)
    fig.text(0.5, 0.005, "large markers joined by the grey line: the Pareto front of the "
             "panel; black edge: beats both pure laws on mean RMSE and mean energy",
             ha="center", va="bottom", fontsize=7)  # fmt: skip
    fig.tight_layout(rect=(0, 0.02, 1, 0.95))
    return _save(fig, out / "figures" / "fig_sweep_pareto.png")


def _fig_sensitivity(t: pd.DataFrame, out: Path) -> Path:
    import matplotlib.pyplot as plt

    from sim.reproduce.figures import _save

    names = list(SENSITIVITY)
    fig, axes = plt.subplots(2, len(names), figsize=(4.0 * len(names), 5.6), squeeze=False)
    for j, name in enumerate(names):
        part = t[t["parameter"] == name]
        for config, g in part.groupby("config", sort=False):
            st = _style(str(config))
            axes[0][j].plot(g["value"], g["false_per_min"], label=str(config), **st)
            axes[1][j].plot(g["value"], g["delay_ms"], label=str(config), **st)
        axes[0][j].set_title(f"BRAKE + Table 9 noise: {name}")
        axes[0][j].set_ylabel("false switches [1/min]")
        axes[1][j].set_ylabel("response delay [ms] (< 0: ahead)")
        axes[1][j].set_xlabel(name)
    axes[0][-1].legend(fontsize=7)
    fig.tight_layout()
    return _save(fig, out / "figures" / "fig_sensitivity.png")


# -- report ---------------------------------------------------------------------------------


def sweep_block(out: Path) -> str:
    """REPRODUCTION.md's sweep table and verdict."""
    from sim.reproduce.store import load_rows

    rows = load_rows(out, "sweep")
    s = summarise_sweep(rows)
    configs = list(dict.fromkeys(s["config"]))
    lines = [
        "| path | demand | s | " + " | ".join(configs) + " |",
        "|---" * (len(configs) + 3) + "|",
    ]
    winners = []
    for (fam, level), pts in s.groupby(["base_trajectory", "demand_level"], sort=False):
        front, wins = set(pareto_front(pts)), set(beats_both(pts))
        winners += [(fam, level, w) for w in wins]
        by = pts.set_index("config")
        cells = []
        for c in configs:
            if c not in by.index:
                cells.append("-")
                continue
            r = by.loc[c]
            cell = f"{r['rmse_m_mean']:.3g} m / {r['energy_kj_mean']:.2f} kJ"
            if r["ground_strikes"]:
                cell += f" ({int(r['ground_strikes'])} hit ground)"
            if c in front:
                cell = f"**{cell}**"
            if c in wins:
                cell += " ★"
            cells.append(cell)
        lines.append(f"| {fam} | {level:.2f} | {by['speed_scale'].iloc[0]:.2f} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    if winners:
        said = []
        for f, lv, c in winners:
            k, n = paired_wins(rows, f, lv, c)
            said.append(f"{c} on {f} at demand {lv:.2f} (in {k} of {n} seeds, seed by seed)")
        verdict = "Beats both pure laws on mean RMSE **and** mean energy: " + "; ".join(said) + "."
    else:
        verdict = ("**No configuration beats both pure laws on RMSE and on energy at any point "
                   "of the sweep.**")  # fmt: skip
    on_rmse = []
    for (fam, level), pts in s.groupby(["base_trajectory", "demand_level"], sort=False):
        by = pts.set_index("config")
        best_pure = min(by.loc[p, "rmse_m_mean"] for p in PURE if p in by.index)
        on_rmse += [f"{c} on {fam} at {level:.2f}" for c, r in by.iterrows()
                    if c not in PURE and r["rmse_m_mean"] < best_pure]  # fmt: skip
    verdict += " On mean RMSE alone (any energy): " + ("; ".join(on_rmse) or "none") + "."
    seeds = rows["seed"].nunique()
    return (
        verdict + "\n\n" + "\n".join(lines)
        + "\n\nCells: mean RMSE / mean energy over the seeds; **bold**: on the Pareto front "
        "of that path (RMSE against energy); ★: beats both pure laws on both. "
        + f"{seeds} seed(s) per cell.\n"
        + made_by(rows)
    )  # fmt: skip


def sensitivity_block(out: Path) -> str:
    """REPRODUCTION.md's sensitivity table."""
    from sim.reproduce.store import load_rows

    rows = load_rows(out, "sensitivity")
    t = summarise_sensitivity(rows)
    configs = list(dict.fromkeys(t["config"]))
    lines = [
        "| parameter | value | " + " | ".join(f"{c}: false/min, delay ms" for c in configs) + " |",
        "|---" * (len(configs) + 2) + "|",
    ]
    for (name, value), g in t.groupby(["parameter", "value"], sort=False):
        by = g.set_index("config")
        cells = []
        for c in configs:
            r = by.loc[c]
            miss = f", {int(r['missed'])} missed" if r["missed"] else ""
            delay = "-" if not math.isfinite(r["delay_ms"]) else f"{r['delay_ms']:.0f}"
            cells.append(f"{r['false_per_min']:.2f}, {delay}{miss}")
        lines.append(f"| {name} | {value:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n" + made_by(rows)
