"""Mixer: inverse of the thrust map, saturation priorities, and signs in the sim."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from autopilot.control.mixer import Mixer, allocation_matrix
from autopilot.control.types import Command
from mavcontract.presets import Preset
from sim.vehicle import Vehicle, hover_state

TS = 0.01


def _wrench(paper: Preset, f: np.ndarray) -> np.ndarray:
    return allocation_matrix(paper.vehicle.arm_m, paper.vehicle.yaw_coeff_m) @ f


def test_round_trip_when_feasible(paper: Preset) -> None:
    mixer = Mixer(paper.vehicle)
    rng = np.random.default_rng(0)
    for _ in range(200):
        f = rng.uniform(2.0, 18.0, 4)
        w = _wrench(paper, f)
        out = mixer.mix(Command(w[0], w[1:], "test"))
        assert np.allclose(out, f, atol=1e-9)


def test_outputs_always_within_limits(paper: Preset) -> None:
    mixer = Mixer(paper.vehicle)
    fmax = paper.vehicle.rotor_max_thrust_n
    for thrust, mx, my, mz in itertools.product(
        [-10.0, 0.0, 40.0, 79.0, 200.0], [-20.0, 0.0, 3.0], [-4.0, 0.0, 20.0], [-3.0, 0.0, 3.0]
    ):
        out = mixer.mix(Command(thrust, np.array([mx, my, mz]), "test"))
        assert np.all(out >= 0.0) and np.all(out <= fmax), (thrust, mx, my, mz, out)


def test_thrust_has_priority_over_yaw(paper: Preset) -> None:
    # Given a feasible thrust and roll moment plus an infeasible yaw moment,
    # the mixer keeps thrust and roll exactly and gives yaw what is left.
    mixer = Mixer(paper.vehicle)
    out = mixer.mix(Command(70.0, np.array([0.5, 0.0, 5.0]), "test"))
    w = _wrench(paper, out)
    assert np.isclose(w[0], 70.0) and np.isclose(w[1], 0.5)
    assert 0.0 < w[3] < 5.0


def test_roll_pitch_kept_when_thrust_saturates(paper: Preset) -> None:
    # At full thrust demand the mixer lowers thrust rather than lose attitude control.
    mixer = Mixer(paper.vehicle)
    out = mixer.mix(Command(80.0, np.array([1.0, -1.0, 0.0]), "test"))
    w = _wrench(paper, out)
    assert np.isclose(w[1], 1.0) and np.isclose(w[2], -1.0)
    assert w[0] < 80.0


@pytest.mark.parametrize("axis", [0, 1, 2])
@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_moment_sign_gives_same_sign_acceleration_in_sim(
    paper: Preset, axis: int, sign: float
) -> None:
    # A positive roll (pitch, yaw) moment command gives positive roll (pitch, yaw)
    # angular acceleration in the simulated vehicle.
    mixer = Mixer(paper.vehicle)
    moment = np.zeros(3)
    moment[axis] = 0.2 * sign
    v = Vehicle(paper.vehicle, hover_state(np.array([0.0, 0.0, -10.0])))
    v.step(mixer.mix(Command(paper.vehicle.hover_thrust_n, moment, "test")), TS)
    rate = v.state[10:13]
    assert np.sign(rate[axis]) == sign
    others = [i for i in range(3) if i != axis]
    assert np.all(np.abs(rate[others]) < 1e-9)
