"""``sim reproduce`` with a user's law: a campaign flies it, and its mistakes are exit 2."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

from sim.reproduce.campaign import run_campaign
from sim.reproduce.cli import _with_sides
from sim.reproduce.tables import summarise, table8

ROOT = Path(__file__).resolve().parents[1]
SIM = [sys.executable, "-m", "sim.cli"]
EXAMPLE = "examples.my_law:MyLaw"


def test_a_campaign_flies_the_example_beside_a_builtin_law() -> None:
    specs = table8(2, "paper", "truth", trajectories=("T2",), laws=(EXAMPLE, "euler"))
    rows = run_campaign(specs)
    frame = pd.DataFrame([{k: v for k, v in r.items() if k != "trace"} for r in rows])
    assert list(frame["law"]) == [EXAMPLE, EXAMPLE, "euler", "euler"]
    assert (frame["exit_status"] == "complete").all() and (frame["law_fault"] == "").all()
    summary = summarise("table8", frame).set_index("law")
    assert summary.loc[EXAMPLE, "flights"] == 2
    assert summary.loc[EXAMPLE, "rmse_m_mean"] < 0.3


def test_sides_go_to_switching_rules_only() -> None:
    (fixed, switched) = table8(
        1, "paper", "truth", trajectories=("T2",), laws=("euler", "switched")
    )
    assert _with_sides(fixed, None, EXAMPLE) == fixed
    side = _with_sides(switched, None, EXAMPLE)
    assert side.choice.label == f"switched[geometric={EXAMPLE}]"
    (row,) = run_campaign([side])
    assert row["law"] == side.choice.label and row["exit_status"] == "complete"


def test_law_mistakes_before_anything_flies(tmp_path: Path) -> None:
    for args, words in (
        (["table6", "--law", EXAMPLE], "--law chooses the laws of table8, atrest, sweep only"),
        (["table8", "--law", "nowhere:Law"], "cannot import 'nowhere'"),
        (["table8", "--geometric-law", "examples.my_law:Nope"], "has no 'Nope'"),
    ):
        out = subprocess.run([*SIM, "reproduce", *args, "--workers", "0", "--out", str(tmp_path)],
                             cwd=ROOT, capture_output=True, text=True, timeout=120,
                             check=False)  # fmt: skip
        assert out.returncode == 2, out.stderr
        assert words in out.stderr and "Traceback" not in out.stderr
        assert not list(tmp_path.iterdir())  # nothing written


def test_the_sweep_flies_a_users_law_beside_the_pure_ones(tmp_path: Path) -> None:
    out = subprocess.run(
        [*SIM, "reproduce", "sweep", "--seeds", "1", "--family", "BRAKE", "--level", "0.7",
         "--no-sensitivity", "--law", EXAMPLE, "--workers", "0", "--out", str(tmp_path),
         "--report", str(tmp_path / "none.md"), "--quiet"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    rows = pd.read_csv(tmp_path / "sweep.csv")
    assert list(rows["law"]) == ["euler", "geometric", EXAMPLE]
    assert (rows["exit_status"] == "complete").all()
    assert (tmp_path / "figures" / "fig_sweep_pareto.png").stat().st_size > 5_000


def test_results_elsewhere_leave_the_committed_report_alone(tmp_path: Path) -> None:
    """``sweep`` (and ``all``) refresh the default report as a side effect only from the
    committed results' directory: a user's ``--out`` elsewhere needs ``--report``."""
    blank = "intro\n<!-- generated: sweep -->\nOLD BLOCK\n<!-- end: sweep -->\n"
    report = tmp_path / "REPRODUCTION.md"  # the default report, in the working directory
    report.write_text(blank)
    args = [*SIM, "reproduce", "sweep", "--seeds", "1", "--family", "BRAKE", "--level", "0.7",
            "--no-sensitivity", "--workers", "0", "--out", "mine", "--quiet"]  # fmt: skip
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    run = subprocess.run(args, cwd=tmp_path, env=env, capture_output=True, text=True,
                         timeout=300, check=False)  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "mine" / "sweep.csv").is_file()
    assert report.read_text() == blank
    assert "REPRODUCTION.md not refreshed: the results are in mine" in run.stderr
    asked = subprocess.run([*args, "--report", "REPRODUCTION.md"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert asked.returncode == 0, asked.stderr
    text = report.read_text()
    assert "--family BRAKE --level 0.7` (7 flights" in text and "OLD BLOCK" not in text
