"""Physics invariants of the vehicle model (sim/vehicle.py)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from autopilot.control.rotation import euler_to_quat, quat_to_rot
from mavcontract.presets import Preset
from sim.vehicle import Vehicle, hover_state

TS = 0.01


def _airborne(paper: Preset, **changes: float) -> Vehicle:
    veh = dataclasses.replace(paper.vehicle, **changes)
    return Vehicle(veh, hover_state(np.array([0.0, 0.0, -10.0])))


def test_hover_with_even_thrust_stays_put(paper: Preset) -> None:
    # Given thrust m g split evenly and zero moments, when flown 10 s,
    # then the vehicle drifts less than 1 mm.
    v = _airborne(paper)
    f = np.full(4, paper.vehicle.hover_thrust_n / 4.0)
    for _ in range(1000):
        v.step(f, TS)
    assert np.linalg.norm(v.state[0:3] - [0.0, 0.0, -10.0]) < 1e-3
    assert np.linalg.norm(v.state[10:13]) < 1e-9


def test_rotor_limit_binds(paper: Preset) -> None:
    # A command for 200 N total produces the 80 N the rotors can give.
    v = _airborne(paper)
    v.step(np.full(4, 50.0), TS)
    assert np.allclose(v.rotor_thrusts, paper.vehicle.rotor_max_thrust_n)
    thrust, _ = v.wrench(np.full(4, 50.0))
    assert thrust == 4 * paper.vehicle.rotor_max_thrust_n
    # vertical acceleration is (80 N - m g)/m upward, not (200 N - m g)/m
    m, g = paper.vehicle.mass_kg, paper.vehicle.gravity_m_s2
    assert np.isclose(-v.state[5] / TS, 80.0 / m - g, rtol=1e-6)


def test_negative_commands_clamp_to_zero(paper: Preset) -> None:
    v = _airborne(paper)
    v.step(np.array([-5.0, 1.0, -1.0, 2.0]), TS)
    assert np.all(v.rotor_thrusts >= 0.0)


def test_torque_free_spin_conserves_momentum_and_so3(paper: Preset) -> None:
    # Given a tumbling body with no moments and gravity cancelled by zero thrust
    # (free fall does not affect rotation), world angular momentum R J w is
    # conserved and R stays orthonormal.
    s = hover_state(np.array([0.0, 0.0, -1000.0]))
    s[6:10] = euler_to_quat(0.3, -0.2, 1.0)
    s[10:13] = [2.0, -1.0, 3.0]
    v = Vehicle(paper.vehicle, s)
    inertia = np.diag([paper.vehicle.jx_kgm2, paper.vehicle.jy_kgm2, paper.vehicle.jz_kgm2])

    def momentum() -> np.ndarray:
        return quat_to_rot(v.state[6:10]) @ inertia @ v.state[10:13]

    l0 = momentum()
    e0 = 0.5 * v.state[10:13] @ inertia @ v.state[10:13]
    for _ in range(1000):
        v.step(np.zeros(4), TS)
    r = quat_to_rot(v.state[6:10])
    assert np.allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(r), 1.0, atol=1e-12)
    assert np.linalg.norm(momentum() - l0) < 1e-6 * np.linalg.norm(l0)
    assert np.isclose(0.5 * v.state[10:13] @ inertia @ v.state[10:13], e0, rtol=1e-6)


def test_motor_lag_is_first_order(paper: Preset) -> None:
    tau = 0.05
    v = _airborne(paper, motor_tau_s=tau)
    steps = int(round(tau / TS))
    for _ in range(steps):
        v.step(np.full(4, 10.0), TS)
    assert np.allclose(v.rotor_thrusts, 10.0 * (1 - np.exp(-1.0)), rtol=1e-9)


def test_ground_contact_sit_takeoff_land(paper: Preset) -> None:
    v = Vehicle(paper.vehicle)  # at rest on the ground
    for _ in range(200):
        v.step(np.full(4, 1.0), TS)  # less than the weight
    assert v.state[2] == 0.0 and np.all(v.state[3:6] == 0.0)
    for _ in range(100):
        v.step(np.full(4, 12.0), TS)  # more than the weight: it climbs
    assert v.state[2] < -0.5
    for _ in range(500):
        v.step(np.zeros(4), TS)  # motors off: it falls and stops on the ground
    assert v.state[2] == 0.0 and np.all(v.state[3:6] == 0.0)


def test_external_force_accelerates(paper: Preset) -> None:
    v = _airborne(paper)
    f = np.full(4, paper.vehicle.hover_thrust_n / 4.0)
    v.step(f, TS, f_ext_n=np.array([3.8, 0.0, 0.0]))
    assert np.isclose(v.state[3], 1.0 * TS, rtol=1e-9)  # 3.8 N / 3.8 kg over one step


def test_deterministic(paper: Preset) -> None:
    rng = np.random.default_rng(3)
    cmds = rng.uniform(5, 15, size=(300, 4))
    runs = []
    for _ in range(2):
        v = _airborne(paper)
        for c in cmds:
            v.step(c, TS)
        runs.append(v.state.copy())
    assert np.array_equal(runs[0], runs[1])


def test_touchdown_is_felt_by_the_accelerometer_once() -> None:
    # Dropped from 10 cm with the rotors off, the vehicle touches down at about
    # sqrt(2 g h) = 1.4 m/s and the ground stops it within a step: the specific
    # force of that step holds the deceleration (upward: negative body z), the
    # next steps read the normal force again (-g), as a resting IMU does.
    from mavcontract.presets import VehicleParams

    prm = VehicleParams()
    veh = Vehicle(prm, hover_state(np.array([0.0, 0.0, -0.1])))
    dt, readings = 0.01, []
    for _ in range(40):
        veh.step(np.zeros(4), dt)
        readings.append(veh.specific_force()[2])
    touch = next(i for i, f in enumerate(readings) if f < -2 * prm.gravity_m_s2)
    v_impact = np.sqrt(2 * prm.gravity_m_s2 * 0.1)
    assert readings[touch] == pytest.approx(-prm.gravity_m_s2 - v_impact / dt, rel=0.15)
    assert np.allclose(readings[touch + 1 :], -prm.gravity_m_s2)
    assert all(abs(f) < 1e-9 for f in readings[: touch - 1])  # free fall before: weightless
