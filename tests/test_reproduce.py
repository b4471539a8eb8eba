"""The reproduction campaigns: definitions, noise, Dask runs, CSV, report, CLI."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mavcontract.presets import get_preset
from mavcontract.trajectory import make_trajectory
from sim.reproduce.campaign import TIMING_COLUMNS, dask_client, expand, run_campaign
from sim.reproduce.definitions import LEAD_TOLERANCE_S, critical_intervals, judge
from sim.reproduce.noise import MeasurementNoise
from sim.reproduce.report import refresh
from sim.reproduce.store import load_rows, load_traces, save_table
from sim.reproduce.tables import summarise

SIM = [sys.executable, "-m", "sim.cli"]


def test_judge_scripted_trace() -> None:
    """Known answer: one critical interval [4.7, 5.4]; a Psi warning at 4.0 (not a P
    warning), a P warning at 4.2, a switch at 4.4 (ahead, justified), a switch-back
    at 5.9, a false switch at 6.6 in straight flight."""
    events = [
        (4.0, "warning", "Psi medium"),
        (4.2, "warning", "P above P_th"),
        (4.4, "switch", "P and Psi high"),
        (5.9, "switch_back", "both low"),
        (6.6, "switch", "P and Psi high"),
        (7.1, "switch_back", "both low"),
    ]
    v = judge(events, [(4.7, 5.4)])
    assert (v.switches, v.false_switches, v.missed) == (2, 1, 0)
    assert v.false_percent == pytest.approx(50.0)
    assert v.delays_s == pytest.approx((4.4 - 4.7,))
    assert v.lead_to_switch_s == pytest.approx((0.2,))
    assert v.lead_to_critical_s == pytest.approx((0.5,))


def test_judge_late_missed_and_too_early() -> None:
    # a switch more than LEAD_TOLERANCE_S before the need is false and answers nothing
    early = 4.7 - LEAD_TOLERANCE_S - 0.1
    v = judge([(early, "switch", ""), (9.0, "switch", "")], [(4.7, 5.4)])
    assert (v.switches, v.false_switches, v.missed, v.delays_s) == (2, 2, 1, ())
    late = judge([(5.0, "switch", "")], [(4.7, 5.4)])
    assert late.delays_s == pytest.approx((0.3,)) and late.false_switches == 0


def test_critical_intervals_of_the_paths() -> None:
    prm = get_preset("paper")
    ts, g = prm.sim.ts_s, prm.vehicle.gravity_m_s2
    assert critical_intervals(make_trajectory("T2"), ts, g) == []  # gentle: never critical
    (brake,) = critical_intervals(make_trajectory("BRAKE"), ts, g)
    assert 4.0 < brake[0] < brake[1] < 6.0  # inside the emergency manoeuvre
    (t1,) = critical_intervals(make_trajectory("T1"), ts, g)
    assert t1[0] == pytest.approx(5.0, abs=0.02)  # the printed jump


def test_noise_offsets_differentiate_to_the_acceleration_noise() -> None:
    noise = MeasurementNoise()
    n, ts = 1000, 0.01
    acc = noise.acceleration(n, ts, np.random.default_rng(5))
    off = noise.position_offsets(n, ts, np.random.default_rng(5))
    second = (off[2:] - 2.0 * off[1:-1] + off[:-2]) / ts**2
    np.testing.assert_allclose(second, acc[2:], atol=1e-9)
    t = np.arange(n) * ts
    calm = acc[(t > 1.0) & (t < 6.0)]
    burst = acc[(t >= noise.burst_start_s) & (t < noise.burst_end_s)]
    assert calm.std() == pytest.approx(noise.sigma_m_s2, rel=0.35)
    jerk = lambda a: np.abs(np.diff(a, axis=0)).mean() / ts  # noqa: E731
    assert jerk(burst) > 3.0 * jerk(calm)  # the burst is high-frequency


@pytest.fixture(scope="module")
def campaign(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict]]:
    """2 seeds x 2 paths x 2 laws through a 2-worker LocalCluster, saved as table8."""
    specs = expand("table8", ("T1F", "T2"), ("euler", "switched"), 2, preset="paper")
    with dask_client(workers=2) as client:
        rows = run_campaign(specs, client)
    for row in rows:
        row["git_commit"] = "test"
    out = tmp_path_factory.mktemp("campaign")
    frame = pd.DataFrame([{k: v for k, v in r.items() if k != "trace"} for r in rows])
    save_table(out, "table8", rows, summarise("table8", frame))
    return out, rows


def test_campaign_rows_in_order_and_schema(campaign: tuple[Path, list[dict]]) -> None:
    out, rows = campaign
    got = [(r["trajectory"], r["law"], r["seed"]) for r in rows]
    want = [(t, law, s) for t in ("T1F", "T2") for law in ("euler", "switched") for s in (0, 1)]
    assert got == want
    frame = load_rows(out, "table8")
    for column in (
        "trajectory",
        "law",
        "preset",
        "estimator",
        "seed",
        "rmse_m",
        "energy_kj",
        "hover_floor_kj",
        "cpu_ms",
        "switches",
        "false_switches",
        "delay_ms",
        "events",
        "git_commit",
    ):
        assert column in frame.columns
    assert (frame["exit_status"] == "complete").all()
    assert (frame["energy_kj"] > frame["hover_floor_kj"]).all()  # nothing flies below hover
    assert frame["ground_strike_s"].isna().all()  # T1F and T2 are flyable: nobody crashes
    t1f = frame[(frame["trajectory"] == "T1F") & (frame["law"] == "switched")]
    assert (t1f["switches"] >= 1).all()  # the feasible turn does need the switch
    assert (frame[frame["law"] == "euler"]["switches"] == 0).all()
    traces = load_traces(out, "table8")
    assert {k[:2] for k in traces} == {
        (t, law) for t in ("T1F", "T2") for law in ("euler", "switched")
    }


def test_campaign_is_deterministic_with_or_without_dask(campaign: tuple[Path, list[dict]]) -> None:
    _, rows = campaign
    specs = expand("table8", ("T1F",), ("switched",), 2, preset="paper")
    again = run_campaign(specs)  # in this process, no Dask
    first = [r for r in rows if r["trajectory"] == "T1F" and r["law"] == "switched"]
    for a, b in zip(first, again, strict=True):
        for key, value in a.items():
            if key in TIMING_COLUMNS or key in ("trace", "git_commit"):
                continue
            if isinstance(value, float) and math.isnan(value):
                assert math.isnan(b[key]), key
            else:
                assert b[key] == value, key
    assert first[0]["rmse_m"] != first[1]["rmse_m"]  # and the seeds do matter


def test_campaign_on_an_existing_cluster_by_address(campaign: tuple[Path, list[dict]]) -> None:
    from distributed import LocalCluster

    _, rows = campaign
    spec = expand("table8", ("T2",), ("euler",), 1, preset="paper")
    with (
        LocalCluster(
            n_workers=1, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
        ) as cluster,
        dask_client(scheduler=cluster.scheduler_address) as client,
    ):
        (row,) = run_campaign(spec, client)
    assert row["rmse_m"] == next(r["rmse_m"] for r in rows if r["trajectory"] == "T2")


def test_report_refreshes_only_its_blocks(
    campaign: tuple[Path, list[dict]], tmp_path: Path
) -> None:
    out, _ = campaign
    report = tmp_path / "REPORT.md"
    report.write_text(
        "# prose kept\n<!-- generated: table8-paper -->\nstale\n<!-- end: table8-paper -->\n"
        "<!-- generated: unknown -->\nleft alone\n<!-- end: unknown -->\ntail kept\n"
    )
    assert refresh(report, out) == 1
    text = report.read_text()
    assert text.startswith("# prose kept\n") and text.endswith("tail kept\n")
    assert "stale" not in text and "left alone" in text
    assert "| T1F | RMSE [m] |" in text
    assert "`sim reproduce table8 --seeds 2 --preset paper`" in text
    assert "| T2 | RMSE [m] |" in text and "2.87 ± 0.15 / 0.59 ± 0.06 / 0.48 ± 0.04" in text
    assert "| +18.6 % / " in text  # the paper's improvement rate beside ours


def test_table6_score_is_min_max_normalised() -> None:
    rows = pd.DataFrame(
        {
            "preset": "paper",
            "law": "switched",
            "p_th": [0.5, 0.5, 0.7, 0.7],
            "false_switches": [2, 2, 0, 0],
            "duration_s": 30.0,
            "delay_ms": [100.0, 100.0, 300.0, 300.0],
            "missed": 0,
            "switches_up": 1,
        }
    )
    s = summarise("table6", rows).set_index("p_th")
    assert s.loc[0.5, "false_per_min"] == pytest.approx(4.0 / 1.0)
    # P_th 0.5: best delay (d = 0), worst false rate (f = 1) -> S = 0.6; P_th 0.7: S = 0.4
    assert s.loc[0.5, "score"] == pytest.approx(0.6)
    assert s.loc[0.7, "score"] == pytest.approx(0.4)


def test_cli_table9_figures_and_bad_input(tmp_path: Path) -> None:
    out = tmp_path / "out"
    run = subprocess.run(
        [
            *SIM,
            "reproduce",
            "table9",
            "--seeds",
            "1",
            "--workers",
            "0",
            "--out",
            str(out),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "table9: 3 flights" in run.stdout
    rows = load_rows(out, "table9")
    assert set(rows["law"]) == {"switched", "proactive", "attitude"}
    assert rows["measurement_noise"].all()
    figs = subprocess.run(
        [*SIM, "reproduce", "figures", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert figs.returncode == 0, figs.stderr
    for name in (
        "fig12_brake_height_error",
        "fig13_brake_warning_timing",
        "fig14_brake_comparison",
    ):
        assert (out / "figures" / f"{name}.png").stat().st_size > 10_000
    report = tmp_path / "R.md"
    report.write_text("<!-- generated: table9 -->\n<!-- end: table9 -->\n")
    missing = subprocess.run(
        [*SIM, "reproduce", "report", "--out", str(tmp_path / "none"), "--report", str(report)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert missing.returncode == 1
    assert "Traceback" not in missing.stderr and "not found" in missing.stderr
    assert report.read_text() == "<!-- generated: table9 -->\n<!-- end: table9 -->\n"  # untouched


def test_the_committed_report_is_what_its_generator_renders() -> None:
    """Every generated block of REPRODUCTION.md equals what ``sim reproduce report``
    renders from the committed results now: a change to the code or a CSV that moves a
    number fails here until the report is refreshed (no block is hand-edited or stale)."""
    from sim.reproduce.report import _BLOCK, BLOCKS, render

    root = Path(__file__).resolve().parents[1]
    text = (root / "REPRODUCTION.md").read_text()
    committed = {m.group(2): m.group(3) for m in _BLOCK.finditer(text)}
    assert set(BLOCKS) <= set(committed)  # every block the generator knows is in the report
    for name in BLOCKS:
        assert render(name, root / "docs" / "reproduction") == committed[name], name


def test_the_cpu_block_reads_what_the_step_cost_benchmark_saves(tmp_path: Path) -> None:
    from sim.reproduce.report import step_cost_block

    root = Path(__file__).resolve().parents[1]
    saved = tmp_path / "step_cost.json"
    run = subprocess.run(
        [sys.executable, str(root / "benchmarks" / "step_cost.py"), "--laws-only", "--pairs", "5",
         "--runs", "2", "--save", str(saved)],
        cwd=root, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    block = step_cost_block(tmp_path)
    rows = [line for line in block.splitlines() if line.startswith(("| 1 |", "| 2 |"))]
    assert len(rows) == 2 and all(line.count("|") == 7 for line in rows)
    assert "| paper (Table 8 CPU, geometric / Euler) | | | 4.74-4.89x |" in block
    assert "--laws-only --pairs 5 --runs 2 --save" in block and "5 interleaved timings" in block


def test_figures_from_the_committed_csvs_alone(tmp_path: Path) -> None:
    """A fresh clone has the CSVs but not the traces (.gitignore): ``figures`` draws
    what they allow and names what it left out and the command that makes it."""
    root = Path(__file__).resolve().parents[1]
    for csv in ("table6.csv", "table8.csv", "table9.csv"):
        (tmp_path / csv).write_bytes((root / "docs" / "reproduction" / csv).read_bytes())
    run = subprocess.run([*SIM, "reproduce", "figures", "--out", str(tmp_path)], cwd=root,
                         capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert run.returncode == 0 and "Traceback" not in run.stderr, run.stderr
    for name in ("fig9_rmse", "fig10_energy", "fig14_brake_comparison", "fig_table6_p_th_sweep"):
        assert (tmp_path / "figures" / f"{name}.png").stat().st_size > 10_000
    needs = f"it needs {tmp_path / 'table8_traces.npz'} (`sim reproduce table8 --out {tmp_path}`"
    assert f"figure fig6 not drawn: {needs}" in run.stderr
    assert "figure fig12 not drawn" in run.stderr and "figure fig9 not drawn" not in run.stderr
