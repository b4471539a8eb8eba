"""References: derivatives agree, the known problems of the printed T1, feasibility."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract.presets import get_preset
from mavcontract.trajectory import TRAJECTORIES, make_trajectory
from sim.reproduce.scaled import scaled

VEH = get_preset("paper").vehicle


def _thrust_demand(name: str) -> np.ndarray:
    tr = make_trajectory(name)
    g = tr.grid(np.arange(0.0, tr.duration_s, 0.001))
    return VEH.mass_kg * np.linalg.norm(g.x_ddot - [0.0, 0.0, VEH.gravity_m_s2], axis=1)


@pytest.mark.parametrize("name", ["T2", "T4", "T1F", "BRAKE"])
def test_derivatives_are_consistent(name: str) -> None:
    # Integrating each derivative reproduces the one below it (trapezoid on 1 ms).
    tr = make_trajectory(name)
    t = np.arange(0.0, tr.duration_s, 0.001)
    g = tr.grid(t)
    # Quintic blends have jerk steps at their ends: the trapezoid then errs by
    # O(h * step) = about 0.01 m/s^2 per blend, hence the looser last bound.
    pairs = ((g.x, g.x_dot, 1e-4), (g.x_dot, g.x_ddot, 1e-4), (g.x_ddot, g.x_dddot, 0.05))
    for lo, hi, tol in pairs:
        integral = lo[0] + np.concatenate(
            [np.zeros((1, 3)), np.cumsum(0.5 * (hi[1:] + hi[:-1]) * 0.001, axis=0)]
        )
        assert np.abs(integral - lo).max() < tol, name


def test_durations() -> None:
    assert make_trajectory("T1").duration_s == 10.0
    assert make_trajectory("T2").duration_s == pytest.approx(2 * np.pi / 0.3)
    assert make_trajectory("T4").duration_s == pytest.approx(20.94, abs=0.01)


def test_ned_conversion_of_the_paper_frame() -> None:
    # T2 starts at paper (x, y, z) = (0, 8, 5): 8 m north, 5 m up.
    assert np.allclose(make_trajectory("T2").sample(0.0).x, [8.0, 0.0, -5.0])


def test_printed_t1_jumps_and_exceeds_thrust() -> None:
    tr = make_trajectory("T1")
    before, after = tr.sample(5.0 - 1e-9), tr.sample(5.0)
    assert np.linalg.norm(after.x - before.x) == pytest.approx(5.0, abs=1e-6)
    assert _thrust_demand("T1").max() > VEH.max_total_thrust_n  # ~125 N > 80 N


@pytest.mark.parametrize("name", ["T1F", "T3F", "BRAKE", "T2", "T4"])
def test_flyable_references_stay_within_thrust(name: str) -> None:
    assert _thrust_demand(name).max() < 0.8 * VEH.max_total_thrust_n


def test_feasible_t1_is_continuous() -> None:
    tr = make_trajectory("T1F")
    t = np.arange(0.0, tr.duration_s, 0.001)
    g = tr.grid(t)
    for a in (g.x, g.x_dot, g.x_ddot):
        assert np.abs(np.diff(a, axis=0)).max() < 0.05


def test_unknown_name_lists_the_choices() -> None:
    with pytest.raises(KeyError, match="T1, T2"):
        make_trajectory("T9")
    assert set(TRAJECTORIES) >= {"T1", "T2", "T3", "T4", "BRAKE"}


@settings(max_examples=30, deadline=None)
@given(
    name=st.sampled_from(sorted(TRAJECTORIES)),
    speed=st.sampled_from([1.0, 0.5, 1.7]),
    fractions=st.lists(st.floats(0.0, 1.0), min_size=1, max_size=40),
)
def test_a_grid_row_equals_the_sample_at_its_time(
    name: str, speed: float, fractions: list[float]
) -> None:
    # The campaigns evaluate whole grids where a sample per time was taken before
    # (critical intervals): the numbers must be the same to the bit, not just close.
    tr = scaled(name, speed)
    t = np.array(fractions) * tr.duration_s
    rows = tr.grid(t).vectors
    for k, tk in enumerate(t):
        assert np.array_equal(rows[k], tr.sample(float(tk)).vector)
