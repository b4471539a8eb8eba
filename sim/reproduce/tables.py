"""The paper's Tables 6, 8 and 9 as campaigns (what to fly) and summaries (what to print).

- Table 6: P_th from 0.40 to 0.80 in steps of 0.05 on the BRAKE path with
  Table 9's measurement noise, for the dual-threshold law and the
  proactive-only law (the paper calibrates P_th on "transient noise in
  trajectory curvature/jerk"; flying both shows what the confirmation layer
  adds). Score S = 0.6 (1 - d) + 0.4 (1 - f), d and f the delay and false-switch
  rate min-max normalised over the whole sweep (both rules), so scores compare across rules.
- Table 8: T1-T4 and the feasible T1F/T3F by the Euler, geometric and switched
  laws.
- Table 9 / Sec. 4.3: BRAKE with the noise by the dual, proactive-only and
  attitude-only rules.
Definitions of false switches, delays and lead times: :mod:`sim.reproduce.definitions`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pandas as pd

from sim.reproduce.campaign import FlightSpec, expand

__all__ = ["CAMPAIGNS", "LAW_CAMPAIGNS", "P_TH_SWEEP", "summarise"]

P_TH_SWEEP = tuple(round(0.40 + 0.05 * i, 2) for i in range(9))
TABLE8_TRAJECTORIES = ("T1", "T2", "T3", "T4", "T1F", "T3F")
TABLE8_LAWS = ("euler", "geometric", "switched")
TABLE6_LAWS = ("switched", "proactive")
TABLE9_LAWS = ("switched", "proactive", "attitude")


def table6(seeds: int, preset: str, estimator: str) -> list[FlightSpec]:
    return [
        FlightSpec("table6", "BRAKE", law, preset, estimator, seed, p_th, True, False)
        for law in TABLE6_LAWS
        for p_th in P_TH_SWEEP
        for seed in range(seeds)
    ]


def table8(
    seeds: int,
    preset: str,
    estimator: str,
    trajectories: tuple[str, ...] = TABLE8_TRAJECTORIES,
    laws: tuple[str, ...] = TABLE8_LAWS,
) -> list[FlightSpec]:
    """Every path by every law; ``laws`` may name a user's law (``module:Class``)."""
    return expand("table8", trajectories, laws, seeds, preset=preset, estimator=estimator)


def table9(seeds: int, preset: str, estimator: str) -> list[FlightSpec]:
    return expand(
        "table9",
        ("BRAKE",),
        TABLE9_LAWS,
        seeds,
        preset=preset,
        estimator=estimator,
        measurement_noise=True,
    )


ATREST_TRAJECTORIES = ("T2", "T4")


def atrest(
    seeds: int, preset: str, estimator: str, laws: tuple[str, ...] = TABLE8_LAWS
) -> list[FlightSpec]:
    """T2 and T4 by the three laws, started at rest at the path's first point (the paper
    does not say how its flights start; ours otherwise start on the path at its speed)."""
    return expand("atrest", ATREST_TRAJECTORIES, laws, seeds, preset=preset,
                  estimator=estimator, at_rest=True)  # fmt: skip


CAMPAIGNS: dict[str, Callable[..., list[FlightSpec]]] = {
    "table6": table6,
    "table8": table8,
    "table9": table9,
    "atrest": atrest,
}


#: the campaigns whose laws ``--law`` may choose (the others compare switching rules)
LAW_CAMPAIGNS = ("table8", "atrest", "sweep")


def _mean_std(g: pd.core.groupby.DataFrameGroupBy, column: str) -> pd.DataFrame:
    return g[column].agg(["mean", "std"]).add_prefix(f"{column}_")


def summarise(table: str, rows: pd.DataFrame) -> pd.DataFrame:
    """The summary of one table's rows (one line per group)."""
    if table in ("sweep", "sensitivity"):
        from sim.reproduce import sweep

        return (
            sweep.summarise_sweep(rows) if table == "sweep" else sweep.summarise_sensitivity(rows)
        )
    if table in ("table8", "atrest"):
        g = rows.groupby(["preset", "trajectory", "law"], sort=False)
        parts = [_mean_std(g, c) for c in ("rmse_m", "energy_kj", "cpu_ms", "switches")]
        out = pd.concat([*parts, g["hover_floor_kj"].mean(), g.size().rename("flights")], axis=1)
        out["completed"] = g["exit_status"].apply(lambda s: int((s == "complete").sum()))
        out["ground_strikes"] = g["ground_strike_s"].apply(lambda s: int(s.notna().sum()))
        return out.reset_index()
    if table == "table6":
        g = rows.groupby(["preset", "law", "p_th"], sort=False)
        out = pd.DataFrame(
            {
                "false_per_min": g["false_switches"].sum() / (g["duration_s"].sum() / 60.0),
                "delay_ms": g["delay_ms"].mean(),
                "delay_ms_std": g["delay_ms"].std(),
                "missed": g["missed"].sum(),
                "switches_up": g["switches_up"].mean(),
                "flights": g.size(),
            }
        ).reset_index()
        out["score"] = np.nan
        for _, idx in out.groupby("preset").groups.items():
            d = _minmax(out.loc[idx, "delay_ms"])
            f = _minmax(out.loc[idx, "false_per_min"])
            out.loc[idx, "score"] = 0.6 * (1.0 - d) + 0.4 * (1.0 - f)
        return out
    if table == "table9":
        g = rows.groupby(["preset", "law"], sort=False)
        out = pd.DataFrame(
            {
                "false_percent": 100.0 * g["false_switches"].sum() / g["switches_up"].sum(),
                "switches_mean": g["switches"].mean(),
                "switches_std": g["switches"].std(),
                "delay_ms": g["delay_ms"].mean(),
                "delay_ms_std": g["delay_ms"].std(),
                "lead_warning_to_switch_ms": g["lead_warning_to_switch_ms"].mean(),
                "lead_warning_to_switch_ms_std": g["lead_warning_to_switch_ms"].std(),
                "lead_warning_to_critical_ms": g["lead_warning_to_critical_ms"].mean(),
                "lead_warning_to_critical_ms_std": g["lead_warning_to_critical_ms"].std(),
                "max_height_error_m": g["max_height_error_m"].mean(),
                "max_height_error_m_std": g["max_height_error_m"].std(),
                "rmse_m": g["rmse_m"].mean(),
                "rmse_m_std": g["rmse_m"].std(),
                "missed": g["missed"].sum(),
                "flights": g.size(),
            }
        )
        return out.reset_index()
    raise KeyError(f"unknown table {table!r}")


def _minmax(values: pd.Series) -> pd.Series:
    """(v - min) / (max - min) over the sweep; 0 where all equal (no spread to normalise)."""
    lo, hi = values.min(), values.max()
    if not np.isfinite(lo) or hi - lo <= 0.0:
        return values * 0.0
    return (values - lo) / (hi - lo)
