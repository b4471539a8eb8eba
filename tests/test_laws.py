"""Control laws: contract, hover, recovery, tracking, bad input."""

from __future__ import annotations

import inspect
import math

import numpy as np
import pytest

from autopilot.control.rotation import euler_to_quat, quat_to_rot
from autopilot.control.types import Command, Reference, State
from autopilot.controller import LAWS, FlightController
from autopilot.supervisor import Law, Variant
from mavcontract.presets import Preset
from mavcontract.trajectory.paths import Piecewise, SinusoidAxis, SinusoidPath
from sim.run import fly
from sim.vehicle import Vehicle

TS = 0.01
HOVER_AT = np.array([0.0, 0.0, -5.0])


def _hover_ref() -> Reference:
    z = np.zeros(3)
    return Reference.of(HOVER_AT, z, z, z, 0.0, 0.0)


@pytest.mark.parametrize("law", list(Law))
def test_contract(preset: Preset, law: Law) -> None:
    ctrl = LAWS[law].factory(preset)
    params = list(inspect.signature(ctrl.update).parameters)
    assert params == ["t", "state", "ref"]
    assert ctrl.name == LAWS[law].name
    s = State.of(HOVER_AT, np.zeros(3), [0.0, 0.0, 0.0, 1.0], np.zeros(3))
    cmd = ctrl.update(0.0, s, _hover_ref())
    assert isinstance(cmd, Command) and cmd.law == LAWS[law].name
    assert cmd.moment_nm.shape == (3,) and np.all(np.isfinite(cmd.moment_nm))
    assert cmd.thrust_n == pytest.approx(preset.vehicle.hover_thrust_n)


def _fly_to_hover(
    preset: Preset, variant: Variant, s0: np.ndarray, seconds: float
) -> tuple[Vehicle, float]:
    veh = Vehicle(preset.vehicle, s0)
    ctrl = FlightController(preset, variant)
    ref = _hover_ref()
    worst_z = 0.0
    for k in range(int(seconds / TS)):
        s = veh.state
        res = ctrl.step(k * TS, State(s), ref)
        veh.step(res.rotor_thrusts_n, TS)
        worst_z = max(worst_z, veh.state[2])
    return veh, worst_z


@pytest.mark.parametrize("variant", [Variant.EULER, Variant.GEOMETRIC])
def test_both_laws_hold_hover(preset: Preset, variant: Variant) -> None:
    s0 = np.zeros(13)
    s0[0:3] = HOVER_AT + [0.3, -0.2, 0.1]
    s0[6:10] = euler_to_quat(0.05, -0.05, 0.1)
    veh, _ = _fly_to_hover(preset, variant, s0, 40.0)  # paper Euler: damping 0.25, slow
    assert np.linalg.norm(veh.state[0:3] - HOVER_AT) < 0.02
    assert np.linalg.norm(veh.state[3:6]) < 0.02


def test_geometric_recovers_from_near_inverted(preset: Preset) -> None:
    # Given 170 deg of roll at 5 m altitude... with room to fall, the geometric
    # law rights the vehicle and returns to hover.
    s0 = np.zeros(13)
    s0[0:3] = [0.0, 0.0, -50.0]
    s0[6:10] = euler_to_quat(math.radians(170.0), 0.0, 0.0)
    veh = Vehicle(preset.vehicle, s0)
    ctrl = FlightController(preset, Variant.GEOMETRIC)
    z = np.zeros(3)
    ref = Reference.of([0.0, 0.0, -50.0], z, z, z, 0.0, 0.0)
    for k in range(int(40.0 / TS)):
        res = ctrl.step(k * TS, State(veh.state), ref)
        veh.step(res.rotor_thrusts_n, TS)
    r = quat_to_rot(veh.state[6:10])
    assert r[2, 2] > math.cos(math.radians(2.0))  # upright within 2 deg
    assert np.linalg.norm(veh.state[0:3] - [0.0, 0.0, -50.0]) < 0.2


def _slow_circle() -> Piecewise:
    path = SinusoidPath(
        SinusoidAxis(terms=((3.0, 0.3, 0.0),)),
        SinusoidAxis(terms=((3.0, 0.3, math.pi / 2),)),
        SinusoidAxis(offset=5.0),
    )
    return Piecewise("circle", "slow test circle, 0.9 m/s", 30.0, [(0.0, path)])


def test_euler_tracks_a_slow_circle(preset: Preset) -> None:
    r = fly(_slow_circle(), Variant.EULER, preset, seed=0)
    assert r.exit_status.name == "COMPLETE"
    tail = slice(len(r.log.t) // 2, None)
    err = np.linalg.norm(r.log.x[tail] - r.log.x_ref[tail], axis=1)
    assert err.max() < 0.1


def test_non_finite_state_never_reaches_a_law(paper: Preset) -> None:
    ctrl = FlightController(paper, Variant.DUAL)
    bad = State.of([np.nan, 0.0, 0.0], np.zeros(3), [0, 0, 0, 1.0], np.zeros(3))
    with pytest.raises(ValueError, match="non-finite"):
        ctrl.step(0.0, bad, _hover_ref())
    inf_ref = Reference.of([0.0, np.inf, 0.0])
    good = State.of(HOVER_AT, np.zeros(3), [0, 0, 0, 1.0], np.zeros(3))
    with pytest.raises(ValueError):
        ctrl.step(0.0, good, inf_ref)
