"""End to end in process: every law on every trajectory, the CLI and its errors."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.supervisor import Variant
from mavcontract.presets import Preset, get_preset
from sim.metrics import hover_power_w
from sim.run import ExitStatus, fly

SIM = [sys.executable, "-m", "sim.cli"]


@pytest.mark.parametrize("trajectory", ["T1", "T2", "T3", "T4"])
@pytest.mark.parametrize("variant", list(Variant))
def test_all_laws_give_finite_metrics(trajectory: str, variant: Variant) -> None:
    r = fly(trajectory, variant, get_preset("paper"), seed=1)
    s = r.summary()
    for key in ("rmse_m", "energy_kj", "hover_floor_kj", "cpu_ms", "max_thrust_n"):
        assert math.isfinite(s[key]), key  # type: ignore[arg-type]
    assert r.exit_status is ExitStatus.COMPLETE
    assert r.max_thrust_n <= 80.0 + 1e-9
    assert r.energy_kj >= 0.95 * r.hover_floor_kj  # nothing flies for less than hovering


def test_hover_energy_equals_the_floor(paper: Preset) -> None:
    v = paper.vehicle
    w = hover_power_w(v.hover_thrust_n, v.yaw_coeff_m, v.k_f)
    # 4 c f sqrt(f / k_f) with f = m g / 4
    f = v.hover_thrust_n / 4
    assert w == pytest.approx(4 * v.yaw_coeff_m * f * math.sqrt(f / v.k_f))


def test_same_seed_same_numbers_other_seed_other_numbers(paper: Preset) -> None:
    a = fly("T4", Variant.DUAL, paper, seed=5)
    b = fly("T4", Variant.DUAL, paper, seed=5)
    c = fly("T4", Variant.DUAL, paper, seed=6)
    assert np.array_equal(a.log.x, b.log.x)
    assert not np.array_equal(a.log.x, c.log.x)


def test_switched_law_switches_on_the_feasible_turn(paper: Preset) -> None:
    r = fly("T1F", Variant.DUAL, paper, seed=0)
    kinds = [e.kind for e in r.events]
    assert "switch" in kinds
    first = kinds.index("switch")
    assert "warning" in kinds[:first]  # a warning precedes the switch
    sw = r.events[first]
    assert sw.p > paper.supervisor.p_th and sw.psi >= paper.supervisor.psi_high


def test_gentle_references_never_leave_euler(paper: Preset) -> None:
    # DESIGN.md: P stays far below P_th on T2 and T4, so the rule keeps Euler.
    for name in ("T2", "T4"):
        r = fly(name, Variant.DUAL, paper, seed=0)
        assert r.switches == 0 and r.log.p.max() < 0.3


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*SIM, *args], capture_output=True, text=True, timeout=120)


def test_cli_json_has_the_documented_keys() -> None:
    out = _run("run", "T1F", "--law", "switched", "--json")
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    for key in (
        "trajectory", "law", "preset", "seed", "duration_s", "rmse_m", "energy_kj",
        "hover_floor_kj", "cpu_ms", "cpu_us_per_step", "switches", "events",
        "max_thrust_n", "wall_s", "realtime_factor",
    ):  # fmt: skip
        assert key in d, key
    assert d["switches"] >= 1
    assert set(d["events"][0]) >= {"t", "kind", "P", "Psi", "law"}


def test_cli_summary_and_plot(tmp_path: Path) -> None:
    png = tmp_path / "flight.png"
    out = _run("run", "T1F", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert "RMSE" in out.stdout and "hover floor" in out.stdout and "switch" in out.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_table8_layout() -> None:
    out = _run("run", "--all", "--preset", "tuned")
    assert out.returncode == 0, out.stderr
    for word in ("RMSE (m)", "Energy (kJ)", "CPU (ms)", "T1", "T4", "geometric", "switched"):
        assert word in out.stdout


@pytest.mark.parametrize(
    ("args", "choices"),
    [
        (("run", "T9"), "t1"),
        (("run", "T2", "--law", "pid"), "switched"),
        (("run", "T2", "--preset", "fast"), "paper"),
        (("run",), "T1"),
    ],
)
def test_bad_choices_one_line_exit_2(args: tuple[str, ...], choices: str) -> None:
    out = _run(*args)
    assert out.returncode == 2
    assert "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and choices in lines[0]


def test_logs_keep_a_skipped_step_empty() -> None:
    # fly's histories are appended step by step; a step that never came (none does in a
    # flight, the guard is for safety) reads as the preallocated arrays had it: NaN
    # state and estimate, zeros elsewhere; a repeated step is overwritten.
    from sim.run import _Logs

    logs = _Logs(estimates=True, nees=False)
    states, refs, rotors, laws, ps, psis, ests, nees = logs.lists
    assert nees is None
    for k in (0, 2, 2):
        if k != len(states):
            logs.resize(k)
        states.append(np.full(13, float(k)))
        refs.append(np.arange(14.0) + k)
        rotors.append(np.full(4, 1.0 + k))
        laws.append(True)
        ps.append(0.5)
        psis.append(0.25)
        ests.append(np.full(13, -1.0))
    log = logs.flight_log(3, 0.01)
    assert np.isnan(log.state[1]).all() and np.isnan(log.estimate[1]).all()  # type: ignore[index]
    assert log.state[2].tolist() == [2.0] * 13 and log.x_ref[2].tolist() == [2.0, 3.0, 4.0]
    assert log.rotor_n[1].tolist() == [0.0] * 4 and log.law.tolist() == [1, 0, 1]
    assert log.p.tolist() == [0.5, 0.0, 0.5] and log.psi.tolist() == [0.25, 0.0, 0.25]
    assert log.nees is None and log.t.tolist() == [0.0, 0.01, 0.02]


@settings(max_examples=40, deadline=None)
@given(name=st.sampled_from(["T1", "T2", "BRAKE"]), extra=st.floats(-1.0, 3.0))
def test_the_reference_ends_at_the_first_step_past_its_duration(name: str, extra: float) -> None:
    # Autopilot finds the step where the held end point takes over with one array
    # comparison (it was a loop over the steps): the same step, k Ts > duration first.
    from autopilot.core import Autopilot
    from mavcontract.presets import NOISE_PRESETS
    from mavcontract.trajectory import make_trajectory

    tr = make_trajectory(name)
    ap = Autopilot(get_preset("paper"), Variant.DUAL, tr, NOISE_PRESETS["mems"],
                   duration_s=tr.duration_s + extra)  # fmt: skip
    first = next((k for k in range(ap.n_steps) if k * ap.ts > tr.duration_s), ap.n_steps)
    assert ap._k_end == first


@given(st.lists(st.lists(st.floats(allow_nan=True), min_size=3, max_size=3), max_size=20),
       st.booleans())  # fmt: skip
def test_log_rows_join_as_concatenate_does(values: list[list[float]], strided: bool) -> None:
    from sim.run import _rows

    rows = [np.array(v) for v in values]
    if strided:  # views with a stride of two: no contiguous bytes, concatenate's way
        rows = [np.repeat(r, 2)[::2] for r in rows]
    got = _rows(rows, 3)
    want = np.concatenate(rows).reshape(len(rows), 3) if rows else np.zeros((0, 3))
    assert got.shape == want.shape and got.tobytes() == want.tobytes()
    got[...] = 0.0  # the histories are writable arrays, as before
