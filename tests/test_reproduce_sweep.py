"""The aggressiveness sweep: scaled paths, the look-ahead supervisor, Pareto and verdict,
and a one-seed tiny campaign end to end (CSV, figures, report block)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.supervisor import Variant
from mavcontract.presets import Preset, get_preset
from mavcontract.trajectory import make_trajectory
from sim.reproduce import sweep
from sim.reproduce.campaign import run_campaign
from sim.reproduce.scaled import TimeScaled, demanded_thrust_ratio, speed_for_ratio
from sim.reproduce.store import save_table
from sim.reproduce.tables import summarise
from sim.run import fly


@settings(max_examples=30, deadline=None)
@given(st.sampled_from(["T1F", "T4", "BRAKE"]), st.floats(0.3, 4.0), st.floats(0.0, 1.0))
def test_time_scaling_keeps_the_curve_and_scales_the_derivatives(
    name: str, s: float, frac: float
) -> None:
    base = make_trajectory(name)
    fast = TimeScaled(base, s)
    assert fast.duration_s == pytest.approx(base.duration_s / s)
    t = frac * fast.duration_s
    a, b = fast.sample(t), base.sample(s * t)
    assert np.allclose(a.x, b.x)  # the same point of the same curve
    assert np.allclose(a.x_dot, s * b.x_dot)
    assert np.allclose(a.x_ddot, s**2 * b.x_ddot)
    assert np.allclose(a.x_dddot, s**3 * b.x_dddot)


def test_speed_for_ratio_hits_the_demanded_thrust(paper: Preset) -> None:
    for name in ("T1F", "T4", "BRAKE"):
        s = speed_for_ratio(name, 0.85, paper.vehicle)
        assert demanded_thrust_ratio(TimeScaled(make_trajectory(name), s), paper.vehicle) == (
            pytest.approx(0.85, abs=1e-6)
        )
    hover = paper.vehicle.hover_thrust_n / paper.vehicle.max_total_thrust_n
    slow = TimeScaled(make_trajectory("T4"), 0.01)
    assert demanded_thrust_ratio(slow, paper.vehicle) == pytest.approx(hover, rel=1e-3)


def test_lookahead_warns_earlier_by_the_horizon(paper: Preset) -> None:
    now = fly("BRAKE", Variant.PROACTIVE, paper, estimator="truth")
    ahead = fly("BRAKE", Variant.PROACTIVE, paper, estimator="truth", lookahead_s=0.5)
    first = [next(e.t for e in r.events if e.kind == "switch") for r in (now, ahead)]
    assert first[0] - first[1] == pytest.approx(0.5, abs=0.02)
    # the laws track the same reference: only the supervisor looks ahead
    assert np.array_equal(now.log.x_ref, ahead.log.x_ref)


def _points(rows: list[tuple[str, float, float]]) -> pd.DataFrame:
    return pd.DataFrame(
        [
            {"config": c, "rmse_m_mean": r, "energy_kj_mean": e, "ground_strikes": 0}
            for c, r, e in rows
        ]  # fmt: skip
    )


def test_pareto_front_and_beating_both_known_answers() -> None:
    pts = _points([("euler", 2.0, 5.0), ("geometric", 0.5, 6.0), ("switched", 1.0, 5.5),
                   ("proactive", 0.4, 4.9), ("attitude", 3.0, 7.0)])  # fmt: skip
    assert sweep.pareto_front(pts) == ["proactive"]  # it dominates every other
    assert sweep.beats_both(pts) == ["proactive"]
    pts = _points([("euler", 2.0, 5.0), ("geometric", 0.5, 6.0), ("switched", 1.0, 5.5)])
    assert sweep.pareto_front(pts) == ["euler", "geometric", "switched"]
    assert sweep.beats_both(pts) == []  # between the two: on the front, beats neither


def test_tiny_sweep_end_to_end(tmp_path: Path) -> None:
    specs = sweep.sweep_specs(1, families=("BRAKE",), levels=(0.7,))
    assert len(specs) == len(sweep.CONFIGS)
    rows = [{**r, "git_commit": "test"} for r in run_campaign(specs)]
    frame = pd.DataFrame(rows)
    assert (frame["exit_status"] == "complete").all()
    assert frame["demand_ratio"].round(3).eq(0.7).all()
    save_table(tmp_path, "sweep", rows, summarise("sweep", frame))
    sens = sweep.sensitivity_specs(1, grid={"p_th": (0.5,)}, configs=(("switched", 0.0),))
    assert len(sens) == 2  # the preset's point and P_th 0.5
    srows = [{**r, "git_commit": "test"} for r in run_campaign(sens)]
    save_table(tmp_path, "sensitivity", srows, summarise("sensitivity", pd.DataFrame(srows)))
    for path in sweep.draw_sweep(tmp_path):
        assert path.stat().st_size > 5_000
    block = sweep.sweep_block(tmp_path)
    assert block.startswith(("Beats both", "**No configuration"))
    assert "| BRAKE | 0.70 |" in block and "sim reproduce sweep --seeds 1" in block
    table = sweep.summarise_sensitivity(pd.DataFrame(srows))
    assert set(table["parameter"]) == {"p_th", "hysteresis", "burst_scale"}
    assert "| p_th | 0.5 |" in sweep.sensitivity_block(tmp_path)
    assert get_preset("paper").supervisor.p_th in set(table["value"])
