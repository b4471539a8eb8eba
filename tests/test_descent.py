"""The LAND descent (autopilot/flight/descent.py): PX4's speeds by height, from rest,
smooth, and still descending at the land speed below the ground."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.flight.brake import Braked
from autopilot.flight.descent import BELOW_GROUND_M, OMEGA_RAD_S, Descent, DescentSpeeds
from autopilot.flight.manager import FlightManager
from autopilot.flight.modes import Mode
from mavcontract.presets import MissionParams

TS = 0.01
PX4 = DescentSpeeds.of(MissionParams())
#: how far the reference's speed may run over the limit at its height [m/s]
OVER_M_S = 0.04


def profile(d: Descent, t_end: float) -> tuple[np.ndarray, ...]:
    ts = np.arange(0.0, t_end, TS)
    vec = np.array([d.at(float(t)).vector for t in ts])
    return ts, vec[:, 2], vec[:, 5], vec[:, 8], vec[:, 11]


def test_the_defaults_are_px4s() -> None:
    assert (PX4.fast_m_s, PX4.land_m_s, PX4.alt1_m, PX4.alt2_m) == (1.5, 0.7, 10.0, 5.0)
    assert PX4.limit(20.0) == 1.5 and PX4.limit(3.0) == 0.7
    assert PX4.limit(7.5) == pytest.approx(1.1)  # halfway between the two heights


def test_from_50_m_fast_high_up_slow_near_the_ground() -> None:
    d = Descent(np.array([3.0, -4.0, -50.0]), PX4, TS)
    ts, z, v, a, _ = profile(d, 60.0)
    assert z[0] == -50.0 and v[0] == 0.0 and a[0] == 0.0  # from rest where LAND began
    high = -z > 12.0
    assert v[high].max() == pytest.approx(1.5, abs=1e-3)  # MPC_Z_V_AUTO_DN
    low = -z < 4.0
    assert np.all(np.abs(v[low] - 0.7) < 0.02)  # MPC_LAND_SPEED
    touchdown = int(np.argmax(z >= 0.0))
    assert v[touchdown] == pytest.approx(0.7, abs=1e-3)
    # 40 m at 1.5 m/s, 5 m at about 1.1, 5 m at 0.7, plus the start: about 40 s
    assert 35.0 < ts[touchdown] < 45.0
    assert d.at(0.0).x[:2].tolist() == [3.0, -4.0]  # straight down


@pytest.mark.parametrize("h0", [0.5, 3.0, 5.0, 7.0, 10.0, 15.0, 40.0, 150.0])
def test_with_px4s_defaults_the_speed_keeps_within_its_limit(h0: float) -> None:
    d = Descent(np.array([0.0, 0.0, -h0]), PX4, TS)
    _, z, v, _, _ = profile(d, d.duration_s)
    over = v - np.array([PX4.limit(-zk) for zk in z])
    assert over.max() <= OVER_M_S


def test_below_the_ground_it_keeps_descending_at_the_land_speed() -> None:
    d = Descent(np.array([0.0, 0.0, -15.0]), PX4, TS)
    later = [d.at(d.duration_s + k) for k in (0.0, 10.0, 100.0)]
    assert later[0].x[2] == pytest.approx(BELOW_GROUND_M, abs=0.01)
    assert later[1].x[2] - later[0].x[2] == pytest.approx(7.0, abs=0.01)
    assert later[2].vector[5] == pytest.approx(0.7)


def test_land_takes_less_than_half_the_old_rest_to_rest_time() -> None:
    """The old LAND was one rest-to-rest step peaking at 0.7 m/s (0.37 m/s on average)."""
    d = Descent(np.array([0.0, 0.0, -15.0]), PX4, TS)
    old_s = 1.875 * (15.0 + BELOW_GROUND_M) / 0.7
    assert d.duration_s < 0.5 * old_s


speeds = st.builds(DescentSpeeds, st.floats(0.5, 4.0), st.floats(0.3, 3.0),
                   st.floats(0.0, 122.0), st.floats(0.0, 122.0))  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(speeds, st.floats(-1.0, 150.0))
def test_any_parameters_give_a_smooth_descent_to_the_ground(sp: DescentSpeeds, h0: float) -> None:
    d = Descent(np.array([0.0, 0.0, -h0]), sp, TS)
    ts, z, v, a, j = profile(d, d.duration_s + 2.0)
    assert np.all(np.isfinite(np.stack([z, v, a, j])))
    assert np.all(np.diff(z) >= -1e-9)  # never climbs
    # no jumps: from rest the response's jerk is omega^2 times the speed it heads for (at
    # most the fast speed: 10.2 m/s^3 at 4 m/s), so a step's acceleration change is of
    # that order times TS; a jump would not shrink with the step
    jerk_scale = OMEGA_RAD_S**2 * max(sp.fast_m_s, sp.land_m_s)
    assert np.abs(np.diff(v)).max() < 0.05
    assert np.abs(np.diff(a)).max() < 2.0 * jerk_scale * TS
    assert z[-1] > 0.0  # it reaches the ground


def test_the_manager_lands_with_the_parameters_it_is_given() -> None:
    slow = DescentSpeeds(0.5, 0.3, 10.0, 5.0)
    fm = FlightManager(2.5, 5.0, 9.3, descent=slow, ts_s=TS)
    x = np.array([0.0, 0.0, -8.0])
    fm._enter(Mode.LAND, 0.0, _state(x))  # as a LAND request enters it
    plan = fm._plan  # at rest: no brake, the descent from where it is
    assert isinstance(plan, Braked) and plan.brake_s == 0.0
    assert isinstance(plan.then, Descent) and plan.then.speeds == slow


def _state(x: np.ndarray):  # type: ignore[no-untyped-def]
    from autopilot.control.types import State

    return State.of(x, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
