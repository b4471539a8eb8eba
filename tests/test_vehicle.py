"""Physics invariants of the vehicle model (sim/vehicle.py)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.control.rotation import euler_to_quat, quat_to_rot
from mavcontract.presets import Preset, get_preset
from sim.vehicle import Vehicle, _derivative, hover_state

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


def _array_rk4(
    s: np.ndarray, f_actual: np.ndarray, f_cmd: np.ndarray, f_ext: np.ndarray, p: np.ndarray,
    dt: float, substeps: int, f_max: float, tau: float,
) -> np.ndarray:  # fmt: skip
    """The vehicle's RK4 step as array expressions (how the kernel read before its
    stages were written in loops), for the bit-for-bit comparison below."""

    def deriv(x: np.ndarray) -> np.ndarray:
        ds = np.empty(13)
        _derivative(x, f_actual, f_ext, p, ds)
        return ds

    h = dt / substeps
    alpha = 1.0 if tau <= 0.0 else 1.0 - math.exp(-h / tau)
    for _ in range(substeps):
        for i in range(4):
            target = min(f_max, max(0.0, f_cmd[i]))
            f_actual[i] += alpha * (target - f_actual[i])
        k1 = deriv(s)
        k2 = deriv(s + 0.5 * h * k1)
        k3 = deriv(s + 0.5 * h * k2)
        k4 = deriv(s + h * k3)
        s = s + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        s[6:10] /= math.sqrt(s[6] ** 2 + s[7] ** 2 + s[8] ** 2 + s[9] ** 2)
        if s[2] >= 0.0 and s[5] >= 0.0:
            s[2] = 0.0
            s[3:6] = 0.0
            s[10:13] = 0.0
    return s


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), substeps=st.integers(1, 4),
       tau=st.sampled_from([0.0, 0.02]), low=st.booleans())  # fmt: skip
def test_rk4_step_equals_its_array_form_to_the_bit(
    seed: int, substeps: int, tau: float, low: bool
) -> None:
    # The kernel's stages are loops over preallocated arrays (a speed-up): every
    # state must come out as the array expressions gave it, bit for bit, with sub-steps,
    # motor lag and ground contact (``low``: starting at or just above the ground).
    rng = np.random.default_rng(seed)
    veh = dataclasses.replace(get_preset("paper").vehicle, motor_tau_s=tau)
    q = euler_to_quat(*rng.normal(0.0, 0.5, 3))
    s = np.concatenate([rng.normal(0.0, 3.0, 3), rng.normal(0.0, 2.0, 3), q,
                        rng.normal(0.0, 1.0, 3)])  # fmt: skip
    if low:
        s[2], s[5] = -abs(rng.normal(0.0, 0.01)), abs(rng.normal(0.0, 1.0))
    vehicle = Vehicle(veh, s)
    vehicle.rotor_thrusts[:] = rng.uniform(0.0, veh.rotor_max_thrust_n, 4)
    f_actual = vehicle.rotor_thrusts.copy()
    cmd = rng.uniform(-1.0, veh.rotor_max_thrust_n + 1.0, 4)
    f_ext = rng.normal(0.0, 2.0, 3)
    want = _array_rk4(s.copy(), f_actual, cmd, f_ext, vehicle._p, TS, substeps,
                      veh.rotor_max_thrust_n, tau)  # fmt: skip
    got = vehicle.step(cmd, TS, f_ext, substeps)
    assert np.array_equal(got, want)
    assert np.array_equal(vehicle.rotor_thrusts, f_actual)
    assert np.array_equal(vehicle.state, got) and not np.shares_memory(got, s)
