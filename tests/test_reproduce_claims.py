"""REPRODUCTION.md's claims table follows the committed results it is made from."""

from __future__ import annotations

import shutil
from pathlib import Path

import pandas as pd

from sim.reproduce.claims import claims_block, max_p

COMMITTED = Path(__file__).resolve().parents[1] / "docs" / "reproduction"


def _row(block: str, claim: str) -> list[str]:
    line = next(x for x in block.splitlines() if x.startswith(f"| {claim} |"))
    return [cell.strip() for cell in line.strip("|").split("|")]


def test_a_verdict_follows_the_results(tmp_path: Path) -> None:
    for name in ("table6.csv", "table8.csv", "table9.csv", "power.csv", "step_cost.json"):
        shutil.copy(COMMITTED / name, tmp_path / name)
    claim = "dual-threshold false switching < 2.1 %, single > 12 %"
    _, ours, holds = _row(claims_block(tmp_path), claim)
    assert ours.startswith("dual 0 %") and holds.startswith("yes for proactive-only")
    # every switch of the dual rule false: 100 %, over 2.1 %
    rows = pd.read_csv(tmp_path / "table9.csv")
    dual = rows["law"] == "switched"
    rows.loc[dual, "false_switches"] = rows.loc[dual, "switches_up"]
    rows.to_csv(tmp_path / "table9.csv", index=False)
    _, ours, holds = _row(claims_block(tmp_path), claim)
    assert ours.startswith("dual 100 %") and holds == "no"


def test_p_stays_far_under_the_threshold_on_t2_and_t4_only() -> None:
    assert max(max_p("T2"), max_p("T4")) < 0.13
    assert max_p("T1F") > 0.65  # the turn of the feasible T1 does cross P_th
