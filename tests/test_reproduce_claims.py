"""REPRODUCTION.md's claims table follows the committed results it is made from, and the
report's readers take any damaged result file without a traceback."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim.reproduce.claims import claims_block, max_p
from sim.reproduce.report import BLOCKS, render
from sim.reproduce.store import ResultsError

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


RESULTS = ("table6.csv", "table8.csv", "table9.csv", "atrest.csv", "sweep.csv",
           "sensitivity.csv", "power.csv", "step_cost.json")  # fmt: skip


@settings(max_examples=12, deadline=None)
@given(
    st.sampled_from(RESULTS),
    st.one_of(
        st.binary(max_size=300),
        st.text(max_size=300).map(str.encode),
        # a real file cut short, or with one line dropped
        st.tuples(st.floats(0.0, 1.0), st.booleans()).map(lambda cut: cut),
    ),
)
def test_any_result_file_makes_its_blocks_or_says_which_cannot(
    tmp_path_factory: pytest.TempPathFactory, name: str, content: object
) -> None:
    """The report's readers on a damaged result file: every block either renders or
    raises ResultsError naming the block (the CLI's one-line error), nothing else."""
    out = tmp_path_factory.mktemp("results")
    for file in RESULTS:
        shutil.copy(COMMITTED / file, out / file)
    if isinstance(content, tuple):
        real = (COMMITTED / name).read_bytes()
        lines = real.splitlines(keepends=True)
        if content[1] and len(lines) > 2:
            del lines[1 + int(content[0] * (len(lines) - 2))]
            content = b"".join(lines)
        else:
            content = real[: int(content[0] * len(real))]
    (out / name).write_bytes(content)  # type: ignore[arg-type]
    for block in BLOCKS:
        try:
            render(block, out)
        except ResultsError as exc:
            assert f"the {block!r} block cannot be made" in str(exc)


def test_sim_reproduce_report_on_a_damaged_file_is_one_line_and_writes_nothing(
    tmp_path: Path,
) -> None:
    out = tmp_path / "results"
    shutil.copytree(COMMITTED, out)
    (out / "power.csv").write_text("a,b\n1,2\n")
    report = tmp_path / "R.md"
    blank = "<!-- generated: power -->\nkept\n<!-- end: power -->\n"
    report.write_text(blank)
    run = subprocess.run([sys.executable, "-m", "sim.cli", "reproduce", "report", "--out",
                          str(out), "--report", str(report)],
                         capture_output=True, text=True, timeout=120, check=False)  # fmt: skip
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert "the 'power' block cannot be made from its results (KeyError: 'trajectory')" in (
        run.stderr
    )
    assert report.read_text() == blank


def test_sim_reproduce_figures_on_a_damaged_csv_names_the_figure(tmp_path: Path) -> None:
    (tmp_path / "table8.csv").write_text("x,y\n1,2\n")
    run = subprocess.run([sys.executable, "-m", "sim.cli", "reproduce", "figures", "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=120,
                         check=False)  # fmt: skip
    assert run.returncode == 1 and "Traceback" not in run.stderr
    assert "figure fig9 cannot be drawn from its results (KeyError: 'preset')" in run.stderr
