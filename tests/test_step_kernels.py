"""The per-step kernels of the in-process flight against the paths they replace, to the bit.

Each speed-up of the flight step (issue 15, section 5) must compute what it
replaced, not something close: flights repeat bit for bit through it
(``benchmarks/same_flights.py``). Each test here holds one kernel against the
previous code, written out (compiled with numba where it was compiled, so the
same BLAS calls are made), on inputs Hypothesis varies.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from autopilot.control.euler import EulerPD
from autopilot.control.geometric import GeometricSE3
from autopilot.control.mixer import Mixer
from autopilot.control.rotation import hat, quat_from_rotvec, quat_multiply, quat_to_rot
from autopilot.control.types import Reference, State, reference_of, state_of
from autopilot.controller import _law_and_mix
from autopilot.estimation.ekf import (
    DIM,
    ErrorStateEKF,
    _inject,
    _joseph,
    _mm,
    _mm_bt,
    _propagate_cov,
    _propagate_nominal,
    _update,
)
from autopilot.estimation.estimator import Estimator
from mavcontract.presets import NOISE_PRESETS, get_preset
from sim.run import to_measurement
from sim.sensors import C_BARO, C_MAG, Reading, SensorSuite, _Normals, due
from sim.vehicle import hover_state, world_to_body
from sim.world import SimulatedVehicle

PAPER = get_preset("paper")
MEMS = NOISE_PRESETS["mems"]
seeds = st.integers(0, 2**32 - 1)


def _same(a: np.ndarray, b: np.ndarray) -> bool:
    """Equal to the bit: values (NaN where NaN) and the signs of zeros."""
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@settings(max_examples=60, deadline=None)
@given(seed=seeds, m=st.sampled_from([1, 3, 6]), density=st.floats(0.0, 1.0))
def test_joseph_form_equals_the_products_it_replaced(seed: int, m: int, density: float) -> None:
    # _update's Joseph step was _mm_bt(_mm(ikh, P), ikh) + _mm_bt(_mm(K, R), K) with
    # ikh = -_mm(K, H) + I; the kernel must give those numbers exactly, for the
    # sensors' H (GPS [I6 0], baro one -1, mag a dense 3x3 block) and any zeros in K
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(DIM, DIM))
    cov = a @ a.T
    k = rng.normal(size=(DIM, m)) * (rng.random((DIM, m)) < density)
    h = np.zeros((m, DIM))
    if m == 6:
        h[:, 0:6] = np.eye(6)
    elif m == 1:
        h[0, 2] = -1.0
    else:
        h[:, 6:9] = rng.normal(size=(3, 3))
    r = np.diag(rng.uniform(0.01, 2.0, m))
    ikh = -_mm(k, h)
    ikh[np.arange(DIM), np.arange(DIM)] += 1.0
    want = _mm_bt(_mm(ikh, cov), ikh) + _mm_bt(_mm(k, r), k)
    got = cov.copy()
    _joseph(got, k, h, r)
    assert _same(got, want)


@njit
def _update_before(
    cov: np.ndarray,
    x: np.ndarray,
    h: np.ndarray,
    r: np.ndarray,
    y: np.ndarray,
    gate: float,
    s_out: np.ndarray,
    si_out: np.ndarray,
    k_out: np.ndarray,
) -> float:  # pragma: no cover - compiled
    """_update and _inject as they were, on _mm's and _inv's new arrays."""
    s_out[:, :] = _mm_bt(_mm(h, cov), h) + r
    n = s_out.shape[0]
    a, inv = s_out.copy(), np.eye(n)
    for c in range(n):  # _inv, as it was
        piv = c
        for i in range(c + 1, n):
            if abs(a[i, c]) > abs(a[piv, c]):
                piv = i
        if piv != c:
            for j in range(n):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
                inv[c, j], inv[piv, j] = inv[piv, j], inv[c, j]
        d = a[c, c]
        for j in range(n):
            a[c, j] /= d
            inv[c, j] /= d
        for i in range(n):
            if i != c and a[i, c] != 0.0:
                f = a[i, c]
                for j in range(n):
                    a[i, j] -= f * a[c, j]
                    inv[i, j] -= f * inv[c, j]
    si_out[:, :] = inv
    d2 = float(y @ (si_out @ y))
    if not d2 <= gate:
        return d2
    k_out[:, :] = _mm(_mm_bt(cov, h), si_out)
    _joseph(cov, k_out, h, r)
    dx = k_out @ y
    for i in range(DIM):
        x[i, 0] += dx[i]
    return d2


@njit
def _inject_before(nom: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    for i in range(6):
        nom[i] += x[i, 0]
    nom[6:10] = quat_multiply(quat_from_rotvec(x[6:9, 0].copy()), nom[6:10].copy())
    for i in range(6):
        nom[10 + i] += x[9 + i, 0]
    x[:, 0] = 0.0


@settings(max_examples=60, deadline=None)
@given(seed=seeds, m=st.sampled_from([1, 3, 6]), gate=st.sampled_from([-1.0, math.inf]),
       tiny=st.booleans())  # fmt: skip
def test_update_and_injection_equal_the_code_they_replaced(
    seed: int, m: int, gate: float, tiny: bool
) -> None:
    # _update and _inject write their products into work arrays (and the injected
    # turn on plain floats) rather than making new ones: the same numbers, to the bit
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(DIM, DIM))
    h = np.zeros((m, DIM))
    h[:, rng.permutation(DIM)[0:m]] = rng.normal(size=(m, m))
    r = np.diag(rng.uniform(0.01, 2.0, m))
    y = rng.normal(size=m)
    nom = rng.normal(size=16)
    nom[6:10] /= np.linalg.norm(nom[6:10])
    got = [a @ a.T, rng.normal(size=(DIM, 1)) * (1e-13 if tiny else 0.1), nom]
    want = [v.copy() for v in got]
    outs = [[np.zeros((m, m)), np.zeros((m, m)), np.zeros((DIM, m))] for _ in range(2)]
    d2 = _update(got[0], got[1], h, r, y, gate, *outs[0])
    assert d2 == _update_before(want[0], want[1], h, r, y, gate, *outs[1])
    _inject(got[2], got[1])
    _inject_before(want[2], want[1])
    for g, w in zip(got + outs[0], want + outs[1], strict=True):
        assert _same(g, w)


@settings(max_examples=40, deadline=None)
@given(seed=seeds, density=st.floats(0.0, 1.0))
def test_covariance_propagation_equals_the_products_it_replaced(seed: int, density: float) -> None:
    # _propagate_cov writes F P F^T into P itself rather than a new array copied there
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(DIM, DIM))
    jac = np.eye(DIM) + rng.normal(size=(DIM, DIM)) * (rng.random((DIM, DIM)) < density)
    qdiag = rng.uniform(0.0, 1e-3, DIM)
    got = a @ a.T
    want = _mm_bt(_mm(jac, got), jac)
    want[np.arange(DIM), np.arange(DIM)] += qdiag
    _propagate_cov(got, jac, qdiag)
    assert _same(got, want)


@njit
def _nominal_before(
    nom: np.ndarray, jac: np.ndarray, f_m: np.ndarray, w_m: np.ndarray, dt: float, g: float
) -> None:  # pragma: no cover - compiled
    """_propagate_nominal as it was, with the rotation helpers' temporary arrays."""
    q = nom[6:10]
    r = quat_to_rot(q)
    f = f_m - nom[13:16]
    rf = r @ f
    jac[:, :] = 0.0
    for i in range(DIM):
        jac[i, i] = 1.0
    for i in range(3):
        jac[i, 3 + i] = dt
        for j in range(3):
            jac[3 + i, 12 + j] = -r[i, j] * dt
            jac[6 + i, 9 + j] = -r[i, j] * dt
    skew = hat(rf)
    for i in range(3):
        for j in range(3):
            jac[3 + i, 6 + j] = -skew[i, j] * dt
    rot = (w_m - nom[10:13]) * dt
    q_mid = quat_multiply(q, quat_from_rotvec(0.5 * rot))
    a = quat_to_rot(q_mid) @ f
    a[2] += g
    for i in range(3):
        nom[i] += nom[3 + i] * dt + 0.5 * a[i] * dt * dt
        nom[3 + i] += a[i] * dt
    nom[6:10] = quat_multiply(q, quat_from_rotvec(rot))


@settings(max_examples=100, deadline=None)
@given(seed=seeds, dt=st.floats(1e-4, 0.05), still=st.booleans(), tiny=st.booleans())
def test_nominal_propagation_equals_the_array_formulas(
    seed: int, dt: float, still: bool, tiny: bool
) -> None:
    # the nominal step on plain floats against the array formulas it replaced: the
    # nominal state and the Jacobian (signed zeros included), also with no turn at all
    # (quat_from_rotvec's small-angle branch) and a turn just above it
    rng = np.random.default_rng(seed)
    nom = rng.normal(size=16) * np.array([10.0] * 3 + [1.0] * 13)
    q = rng.normal(size=4)
    nom[6:10] = q / np.linalg.norm(q)
    f = rng.normal(size=3) * 5.0 + [0.0, 0.0, -9.8]
    w = rng.normal(size=3)
    if still:
        w = nom[10:13].copy()
    elif tiny:
        w = nom[10:13] + 1e-10 * rng.normal(size=3)
    ours, before = nom.copy(), nom.copy()
    jac_ours, jac_before = np.full((DIM, DIM), 7.0), np.full((DIM, DIM), 7.0)
    _propagate_nominal(ours, jac_ours, f, w, dt, 9.81)
    _nominal_before(before, jac_before, f, w, dt, 9.81)
    assert _same(ours, before)
    assert _same(jac_ours, jac_before)


def _filter(rng: np.random.Generator) -> ErrorStateEKF:
    ekf = ErrorStateEKF(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    q = rng.normal(size=4)
    a = rng.normal(size=(DIM, DIM)) * 0.1
    ekf.initialize(rng.normal(size=3), rng.normal(size=3), q / np.linalg.norm(q),
                   0.01 * rng.normal(size=3), 0.1 * rng.normal(size=3), a @ a.T)  # fmt: skip
    return ekf


finite_or_not = st.one_of(
    st.floats(-50.0, 50.0), st.sampled_from([math.nan, math.inf, -math.inf, 1e308, -1e308])
)


@settings(max_examples=150, deadline=None)
@given(seed=seeds, z=st.lists(finite_or_not, min_size=6, max_size=6), dt=st.floats(1e-3, 0.02))
def test_prediction_if_finite_is_the_prediction_or_nothing(
    seed: int, z: list[float], dt: float
) -> None:
    # propagate_imu_if_finite runs propagate_imu exactly when the estimator's old test
    # (the plain sum of the six numbers is finite: an overflowing sum is not) passed,
    # and writes the estimate a State would hold; otherwise nothing changes, Q included
    rng = np.random.default_rng(seed)
    ours = _filter(rng)
    ref = _filter(np.random.default_rng(seed))
    ref.propagate_imu(np.zeros(6), 0.0123, np.zeros(3))  # a Q of another step, on both
    ours.propagate_imu(np.zeros(6), 0.0123, np.zeros(3))
    zz = np.array(z)
    rate, rate_ref, state = np.zeros(3), np.zeros(3), np.full(13, 5.0)
    before = (ours.nominal.copy(), ours.P.copy(), ours.Q.copy(), ours._q_dt)
    ran = ours.propagate_imu_if_finite(zz, dt, rate, state)
    assert ran is math.isfinite(sum(zz.tolist()))
    if ran:
        ref.propagate_imu(zz, dt, rate_ref)
        assert _same(ours.nominal, ref.nominal) and _same(ours.P, ref.P)
        assert _same(ours.P_prior, ref.P_prior) and _same(rate, rate_ref)
        assert _same(ours.Q, ref.Q)
        assert _same(state, np.concatenate([ours.nominal[0:10], rate]))
    else:
        assert _same(ours.nominal, before[0]) and _same(ours.P, before[1])
        assert _same(ours.Q, before[2]) and ours._q_dt == before[3]
        assert _same(state, np.full(13, 5.0)) and _same(rate, np.zeros(3))


unit = st.floats(-1.0, 1.0)


@settings(max_examples=150, deadline=None)
@given(seed=seeds, law=st.sampled_from(["euler", "geometric"]), scale=st.floats(0.0, 30.0))
def test_law_and_mixer_in_one_call_equal_update_then_mix(seed: int, law: str, scale: float) -> None:
    # the fused kernel against law.update then Mixer.mix, on states and references far
    # enough off (``scale``) to saturate the mixer
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    state = State.of(scale * rng.normal(size=3), scale * rng.normal(size=3),
                     q / np.linalg.norm(q), rng.normal(size=3))  # fmt: skip
    ref = Reference(np.concatenate([scale * rng.normal(size=12), rng.normal(size=2)]))
    built = (EulerPD(PAPER.euler, PAPER.vehicle) if law == "euler"
             else GeometricSE3(PAPER.geometric, PAPER.vehicle))  # fmt: skip
    mixer = Mixer(PAPER.vehicle)
    cmd = built.update(0.0, state, ref)
    want = mixer.mix(cmd)
    moment, rotors = np.empty(3), np.empty(4)
    thrust = _law_and_mix(0 if law == "euler" else 1, state.vector, ref.vector, built.gains,
                          *mixer.figures, moment, rotors)  # fmt: skip
    assert _same(rotors, want)
    assert type(thrust) is float and _same(np.array(thrust), np.array(cmd.thrust_n))
    assert _same(moment, cmd.moment_nm)


@settings(max_examples=50, deadline=None)
@given(v=st.lists(st.floats(allow_nan=True), min_size=14, max_size=14))
def test_states_and_references_built_fast_are_the_dataclasses(v: list[float]) -> None:
    vec = np.array(v)
    x = vec[0:13]
    s, r = state_of(x), reference_of(vec)
    assert type(s) is State and type(r) is Reference
    assert s.vector is x and r.vector is vec  # not copied, as State(x) does not copy
    assert repr(s) == repr(State(x)) and repr(r) == repr(Reference(vec))
    for obj in (s, r):
        with pytest.raises(dataclasses.FrozenInstanceError):
            obj.vector = vec  # type: ignore[misc]


def _slow_sensors_before(suite: SensorSuite, t: float, state: np.ndarray) -> list[Reading]:
    """SensorSuite.sample's barometer and magnetometer as they were (Reading(...) and
    normal(1)[0]), on a suite whose IMU and GPS have just been sampled at ``t``."""
    prm, normal, out = suite.prm, suite._n.take, []
    if due(suite.clocks, C_BARO, t):
        alt = -state[2] + suite.biases[6] + prm.baro_noise_m * normal(1)[0]
        out.append(Reading("baro", t, np.array([alt])))
    if due(suite.clocks, C_MAG, t):
        m = world_to_body(state[6:10]) @ suite._mag_ned + prm.mag_noise_gauss * normal(3)
        out.append(Reading("mag", t, m))
    return out


@pytest.mark.parametrize("block", [14, 16, 8192])
def test_baro_and_mag_readings_are_those_of_the_code_they_replaced(block: int) -> None:
    # sample() takes the barometer's noise number straight from the block of normals
    # and builds its Readings without the NamedTuple's __new__: the same readings, and
    # the same numbers left for the next draws (small blocks: refills at every place)
    new, old = (SensorSuite(MEMS, np.random.default_rng(5)) for _ in range(2))
    new._n, old._n = (_Normals(np.random.default_rng(6), block) for _ in range(2))
    state = hover_state(np.array([1.0, 2.0, -10.0]))
    state[6:10] = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    force = np.array([0.0, 0.0, -PAPER.vehicle.gravity_m_s2])
    kinds = set()
    for j in range(300):
        t = j * 0.01
        got = new.sample(t, state, force)
        clocks = old.clocks[[C_BARO, C_MAG]]
        old.clocks[[C_BARO, C_MAG]] = math.inf  # its IMU and GPS alone first
        want = old.sample(t, state, force)
        old.clocks[[C_BARO, C_MAG]] = clocks
        want += _slow_sensors_before(old, t, state)
        assert [r[0:2] + r[3:5] for r in got] == [r[0:2] + r[3:5] for r in want]
        assert all(type(g) is Reading and _same(g.z, w.z) for g, w in zip(got, want, strict=True))
        kinds |= {r.kind for r in got}
    assert kinds == {"imu", "gps", "baro", "mag"} and new._n._i == old._n._i


@settings(max_examples=50, deadline=None)
@given(seed=seeds, t=st.floats(-5.0, 60.0))
def test_the_carried_state_is_the_run_in_formula(seed: int, t: float) -> None:
    # carried_state adds v dt to the position in place: the numbers of p + v dt
    rng = np.random.default_rng(seed)
    world = SimulatedVehicle(PAPER.vehicle, rng.normal(size=13) * 10.0, None, rng, 2.0, None)
    want = world.start.copy()
    want[0:3] = world.start[0:3] + world.start[3:6] * (t - world.run_in_s)
    assert _same(world.carried_state(t), want)


def test_estimator_step_with_non_finite_imu_samples_equals_the_general_path() -> None:
    # Estimator.step tests an IMU sample's finiteness in the prediction's compiled call
    # and takes the estimate that call writes. Fed NaN, inf and overflowing IMU samples
    # at new time stamps, and steps with and without other sensors, it must give the
    # general path's estimates (each measurement through the finiteness test, then
    # _gather or _fuse, then state()) bit for bit, and count the same drops, whether
    # the readings were queued (push_all) or handed to step, or some of each.
    rng = np.random.default_rng(11)
    suite = SensorSuite(MEMS, rng)
    state = hover_state(np.array([0.0, 0.0, -10.0]))
    force = np.array([0.0, 0.0, -PAPER.vehicle.gravity_m_s2])
    fast = Estimator(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    general = Estimator(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    bad = (np.full(6, np.nan), np.array([0.0, 0.0, math.inf, 0, 0, 0]), np.full(6, 1e308))
    seen = dropped = 0
    for j in range(int(PAPER.estimator.align_s / 0.01) + 300):
        t = j * 0.01
        ms = [to_measurement(r) for r in suite.sample(t, state, force)]
        if j % 29 == 0 and j > 0:  # the step's IMU sample spoilt, its time stamp new
            ms[0] = ms[0]._replace(z=bad[j % 3])
            dropped += 1
        if j % 3 == 0:  # queued, then stepped
            fast.push_all(ms)
            got = fast.step(t)
        elif j % 3 == 1:  # given to the step
            got = fast.step(t, ms)
        else:  # some queued, the rest given
            fast.push_all(ms[:1])
            got = fast.step(t, ms[1:])
        for m in ms:
            if not math.isfinite(sum(m.z.tolist())):
                general.non_finite += 1
            elif general.aligned:
                general._fuse(m)
            else:
                general._gather(m, t)
        want = general.state() if general.aligned else None
        assert (got is None) == (want is None)
        if got is not None and want is not None:
            seen += 1
            assert _same(got.vector, want.vector)
            assert _same(fast.ekf.P, general.ekf.P)
    assert seen >= 250 and fast.non_finite == general.non_finite >= dropped > 0


@settings(max_examples=20, deadline=None)
@given(seed=seeds, wind=st.floats(-20.0, 20.0))
def test_sensors_on_thrusting_read_what_they_read_on_the_specific_force(
    seed: int, wind: float
) -> None:
    # SensorSuite.sample given what the specific force is made of (Thrusting: one
    # compiled call) against the same suite given Vehicle.specific_force: the same
    # readings and biases, step after step, across the normal-number blocks' ends
    # (a block of 8192 serves 630 steps), in flight and resting on the ground
    from sim.vehicle import Thrusting, Vehicle

    rng = np.random.default_rng(seed)
    ours, theirs = (
        SensorSuite(MEMS, np.random.default_rng(seed)),
        SensorSuite(MEMS, np.random.default_rng(seed)),
    )
    veh = Vehicle(PAPER.vehicle, hover_state(np.array([0.0, 0.0, -3.0])))
    f_ext = np.array([wind, 0.0, 0.0])
    touched = False
    for j in range(700):
        t = j * 0.01
        if veh.impact_m_s2 is None:
            th = Thrusting(veh.rotor_thrusts, f_ext, veh.mass_kg, veh.gravity_m_s2)
            got = ours.sample(t, veh.state, th)
        else:
            touched = True
            got = ours.sample(t, veh.state, veh.specific_force(f_ext))
        want = theirs.sample(t, veh.state, veh.specific_force(f_ext))
        assert [(r.kind, r.t) for r in got] == [(r.kind, r.t) for r in want]
        assert all(_same(a.z, b.z) for a, b in zip(got, want, strict=True))
        assert _same(ours.biases, theirs.biases)
        climb = 1.2 if j < 150 else 0.6  # up, then down onto the ground
        hover = veh.mass_kg * veh.gravity_m_s2 / 4.0
        veh.step(np.full(4, climb * hover) + 0.01 * rng.normal(size=4), 0.01, f_ext)
    assert touched and veh.on_ground


@settings(max_examples=15, deadline=None)
@given(seed=seeds, latency=st.sampled_from([0.0, 0.03, 0.1]), gust=st.booleans())
def test_the_step_with_the_next_imu_sample_equals_actuate_then_sense(
    seed: int, latency: float, gust: bool
) -> None:
    # SimulatedVehicle.actuate_then_imu (the vehicle's step and the next IMU sample in
    # one compiled call) against actuate, then sense: the same states, rotor thrusts,
    # touchdown, readings and sensor biases, step after step through the run-in, the
    # release, a gust, a GPS latency queue, the noise blocks' ends and a fall onto the
    # ground. Where it senses nothing, sense gives the step's readings.
    from sim.wind import T3_GUST

    prm = dataclasses.replace(MEMS, gps_latency_s=latency)
    start = hover_state(np.array([0.0, 0.0, -2.0]))
    start[3] = 1.0
    worlds = [SimulatedVehicle(PAPER.vehicle, start, prm, np.random.default_rng(seed), 1.0,
                               T3_GUST if gust else None) for _ in range(2)]  # fmt: skip
    ours, theirs = worlds
    rng = np.random.default_rng([seed, 7])
    hover = PAPER.vehicle.mass_kg * PAPER.vehicle.gravity_m_s2 / 4.0
    z_next, ahead, blocks = None, 0, 0
    for j in range(1100):
        t, t_next = j * 0.01, (j + 1) * 0.01
        want = theirs.sense(t)
        if z_next is None:
            got = ours.sense(t)
        else:
            ahead += 1
            got = [Reading("imu", t, z_next)]
        assert [(r.kind, r.t) for r in got] == [(r.kind, r.t) for r in want]
        assert all(_same(a.z, b.z) for a, b in zip(got, want, strict=True))
        assert _same(ours.sensors.biases, theirs.sensors.biases)  # type: ignore[union-attr]
        blocks += ours.sensors._n._i < 13  # type: ignore[union-attr]  # a new block began
        climb = 1.1 if j < 500 else 0.3  # released at 1 s, up, then down onto the ground
        rotors = np.full(4, climb * hover) + 0.02 * rng.normal(size=4)
        armed = j >= 100
        theirs.actuate(t, armed, rotors, 0.01)
        z_next = ours.actuate_then_imu(t, armed, rotors, 0.01, 1, t_next)
        a, b = ours.vehicle, theirs.vehicle
        assert _same(a.state, b.state) and _same(a.rotor_thrusts, b.rotor_thrusts)
        assert (a.impact_m_s2 is None) == (b.impact_m_s2 is None)
    assert ours.vehicle.on_ground and ahead > 400 and blocks >= 1


def test_the_controller_flies_the_laws_it_was_given() -> None:
    # FlightController.step picks its side's law by identity from a pair it keeps: a
    # new mapping of laws must be what the next step flies, and the mapping it shows
    # cannot be changed in place behind that pair's back
    from autopilot.controller import FlightController
    from autopilot.supervisor import Law, Variant

    ctrl = FlightController(PAPER, Variant.EULER)
    state = State.of([0.0, 0.0, -5.0], [1.0, 0.0, 0.0], [0.05, 0.0, 0.0, 1.0], [0.1, 0.0, 0.0])
    ref = Reference.of([1.0, 0.5, -5.0], [1.0, 0.0, 0.0], [0.0, 0.5, 0.0])
    geometric = ctrl.laws[Law.GEOMETRIC]
    with pytest.raises(TypeError):
        ctrl.laws[Law.EULER] = geometric  # type: ignore[index]
    ctrl.laws = {Law.EULER: geometric, Law.GEOMETRIC: geometric}
    got = ctrl.step(0.0, state, ref)
    want = ctrl.mixer.mix(geometric.update(0.0, state, ref))
    assert got.command.law == "geometric" and _same(got.rotor_thrusts_n, want)


@settings(max_examples=15, deadline=None)
@given(seed=seeds, spoil=st.integers(2, 40), stale=st.integers(2, 40), queue=st.integers(2, 40))
def test_estimator_step_on_an_imu_sample_alone_equals_step(
    seed: int, spoil: int, stale: int, queue: int
) -> None:
    # Estimator.step_imu(t, t_imu, z) against step(t, [Measurement(IMU, t_imu, z, 0)])
    # through alignment and flight: NaN, inf or overflowing samples, stale time stamps
    # (not after the last sample's), and measurements left queued before the step
    rng = np.random.default_rng(seed)
    suite = SensorSuite(MEMS, rng)
    state = hover_state(np.array([0.0, 0.0, -10.0]))
    force = np.array([0.0, 0.0, -PAPER.vehicle.gravity_m_s2])
    fast = Estimator(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    general = Estimator(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    bad = (np.full(6, np.nan), np.array([0.0, 0.0, math.inf, 0, 0, 0]), np.full(6, 1e308))
    alone = 0
    for j in range(int(PAPER.estimator.align_s / 0.01) + 120):
        t = j * 0.01
        ms = [to_measurement(r) for r in suite.sample(t, state, force)]
        if j % queue == 0 and len(ms) > 1:  # the slower sensors queued before the step
            fast.push_all(ms[1:])
            general.push_all(ms[1:])
            ms = ms[:1]
        if len(ms) != 1:
            got, want = fast.step(t, ms), general.step(t, ms)
        else:
            m = ms[0]
            if j % spoil == 0:
                m = m._replace(z=bad[j % 3])
            if j % stale == 0:
                m = m._replace(t=m.t - 0.02 * (j % 2))  # repeated or older
            alone += 1
            got, want = fast.step_imu(t, m.t, m.z), general.step(t, [m])
        assert (got is None) == (want is None)
        if got is not None and want is not None:
            assert _same(got.vector, want.vector)
        assert _same(fast.ekf.P, general.ekf.P) and _same(fast.ekf.nominal, general.ekf.nominal)
        assert fast.non_finite == general.non_finite and fast._t_imu == general._t_imu
    assert alone > 100 and fast.aligned


def test_warm_up_loads_every_kernel_an_ekf_flight_calls() -> None:
    # after warm_up no compiled function of the autopilot gains a signature in a flight
    # on the EKF (through alignment and the switched laws): nothing waits for the JIT
    import sys

    from numba.core.registry import CPUDispatcher

    from autopilot.core import warm_up
    from autopilot.supervisor import Variant
    from sim.run import fly

    def signatures() -> dict[str, int]:
        return {
            f"{name}.{key}": len(value.signatures)
            for name, module in list(sys.modules.items())
            if name.startswith("autopilot")
            for key, value in list(vars(module).items())
            if isinstance(value, CPUDispatcher)
        }

    warm_up(PAPER)
    before = signatures()
    fly("T2", Variant.DUAL, PAPER, seed=0, estimator="ekf", duration_s=3.0)
    after = signatures()
    assert {k: v for k, v in after.items() if v != before.get(k, 0)} == {}
    assert before["autopilot.controller._law_and_mix"] == 1
