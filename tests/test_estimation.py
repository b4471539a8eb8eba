"""The EKF: alignment, consistency, outliers, dropouts, bad data, flying on it."""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import chi2

from autopilot.control.rotation import euler_to_quat, hat, quat_to_rot
from autopilot.estimation.ekf import ErrorStateEKF
from autopilot.estimation.estimator import Estimator
from autopilot.supervisor import Variant
from mavcontract.presets import NOISE_PRESETS, Preset, get_preset
from sim.run import ExitStatus, attitude_error_rad, fly, to_measurement
from sim.sensors import Reading, SensorSuite
from sim.vehicle import Vehicle, hover_state

MEMS = NOISE_PRESETS["mems"]
PAPER = get_preset("paper")


def test_stationary_start_converges(paper: Preset) -> None:
    # Given 30 s on the ground with MEMS sensors (turn-on gyro bias 0.005 rad/s
    # 1-sigma), the filter aligns and then holds attitude within 1 deg of truth,
    # and its gyro-bias estimate is within 0.5 mrad/s and no longer moving.
    s = hover_state()
    s[6:10] = euler_to_quat(0.04, -0.03, 0.8)
    veh = Vehicle(paper.vehicle, s)
    sensors = SensorSuite(MEMS, np.random.default_rng(7))
    est = Estimator(MEMS, paper.estimator, paper.vehicle.gravity_m_s2)
    ts = paper.sim.ts_s
    bias_hist = []
    att_err = []
    for k in range(int(30.0 / ts)):
        t = k * ts
        for r in sensors.sample(t, veh.state, veh.specific_force()):
            est.push(to_measurement(r))
        state = est.step(t)
        if state is not None:
            att_err.append(attitude_error_rad(state.q, veh.state[6:10]))
            bias_hist.append(est.ekf.bg.copy())
    assert est.aligned and est.converged and est.healthy
    assert math.degrees(max(att_err[-1000:])) < 1.0
    assert np.abs(est.ekf.bg - sensors.gyro_bias).max() < 5e-4
    drift = np.abs(bias_hist[-1] - bias_hist[-500]).max()  # over the last 5 s
    assert drift < 1e-4


def _anees(filter_scale: float, runs: int = 20) -> float:
    """Time average of the run-averaged position+velocity NEES on T2 (10 s, geometric law)."""
    assumed = None
    if filter_scale != 1.0:
        fields = ("accel_noise_m_s2", "gyro_noise_rad_s", "gps_pos_noise_m", "gps_alt_noise_m",
                  "gps_vel_noise_m_s", "baro_noise_m", "mag_noise_gauss")  # fmt: skip
        assumed = dataclasses.replace(MEMS, **{f: getattr(MEMS, f) * filter_scale for f in fields})
    nees = [
        fly("T2", Variant.GEOMETRIC, PAPER, seed, duration_s=10.0, estimator="ekf",
            record_nees=True, filter_noise=assumed).log.nees
        for seed in range(runs)
    ]  # fmt: skip
    return float(np.mean(np.mean(nees, axis=0)[100:]))  # skip the first second


def _interval(runs: int = 20, dof: int = 6) -> tuple[float, float]:
    """95 % interval of the average NEES of ``runs`` runs (Bar-Shalom): chi2(runs*dof)/runs."""
    return (
        float(chi2.ppf(0.025, runs * dof)) / runs,
        float(chi2.ppf(0.975, runs * dof)) / runs,
    )


def test_nees_is_consistent() -> None:
    lo, hi = _interval()  # [4.58, 7.61] for 20 runs of 6 dof
    assert lo == pytest.approx(4.58, abs=0.01) and hi == pytest.approx(7.61, abs=0.01)
    assert lo < _anees(1.0) < hi


def test_nees_flags_a_mistuned_filter() -> None:
    # The same test would fail for a filter that assumes 3x too little noise
    # (over-confident) or 3x too much (under-confident).
    lo, hi = _interval()
    assert _anees(1.0 / 3.0) > hi
    assert _anees(3.0) < lo


def _hooked(hook, trajectory: str = "T2", seconds: float = 15.0):  # type: ignore[no-untyped-def]
    return fly(trajectory, Variant.GEOMETRIC, PAPER, 3, duration_s=seconds, estimator="ekf",
               sensors_hook=hook)  # fmt: skip


def test_gps_outlier_is_rejected() -> None:
    # One GPS fix 50 m off at t = 5 s: rejected, counted; the estimate moves by
    # less than 5 cm in that step.
    hit: list[float] = []

    def hook(t: float, readings: list[Reading]) -> list[Reading]:
        out = []
        for r in readings:
            if r.kind == "gps" and t >= 5.0 and not hit:
                hit.append(t)
                r = r._replace(z=r.z + [50.0, 0, 0, 0, 0, 0])
            out.append(r)
        return out

    clean, bad = _hooked(lambda t, r: r), _hooked(hook)
    assert bad.rejected["gps"] == clean.rejected["gps"] + 1
    k = int(round(hit[0] / PAPER.sim.ts_s))
    jump = np.linalg.norm(bad.log.estimate[k, 0:3] - clean.log.estimate[k, 0:3])
    assert jump < 0.05
    assert bad.exit_status is ExitStatus.COMPLETE


def test_gps_rejected_for_long_resets_to_it() -> None:
    # From t = 5 s every GPS fix is 20 m north of the truth: the gate rejects the
    # first ones; after gps_reset_s of rejections the filter takes position and
    # velocity from GPS (it cannot tell a lasting offset from its own drift, as
    # after an unseen jolt) and fuses GPS again from there.
    shift = np.array([20.0, 0, 0, 0, 0, 0])

    def hook(t: float, readings: list[Reading]) -> list[Reading]:
        return [r._replace(z=r.z + shift) if r.kind == "gps" and t >= 5.0 else r
                for r in readings]  # fmt: skip

    r = _hooked(hook, seconds=12.0)
    reset_s = PAPER.estimator.gps_reset_s
    k_after = int(round((5.0 + reset_s + 1.0) / PAPER.sim.ts_s))
    north_err = r.log.estimate[:, 0] - r.log.state[:, 0]
    assert np.abs(north_err[300:480]).max() < 1.0  # before the offset: on the truth
    assert np.abs(north_err[k_after:] - 20.0).max() < 1.0  # after the reset: on GPS
    assert r.rejected["gps"] > 0  # the gate did reject the first shifted fixes


def test_gps_dropout_degrades_and_recovers() -> None:
    # No GPS for 5 s (t = 5-10 s): the position error grows but stays under 3 m;
    # 3 s after GPS returns it is back under 0.3 m; the flight completes.
    def hook(t: float, readings: list[Reading]) -> list[Reading]:
        return [r for r in readings if not (r.kind == "gps" and 5.0 <= t < 10.0)]

    r = _hooked(hook, seconds=16.0)
    err = np.linalg.norm(r.log.estimate[:, 0:3] - r.log.state[:, 0:3], axis=1)
    assert r.exit_status is ExitStatus.COMPLETE
    assert err[500:1000].max() > 2 * err[300:500].max()  # it did degrade
    assert err[500:1000].max() < 3.0
    assert err[1300:].max() < 0.3


def test_bad_sensor_data_never_reaches_the_laws() -> None:
    # NaN and inf readings from every sensor for one second: each is counted and
    # dropped; what the laws fly on stays finite.
    def hook(t: float, readings: list[Reading]) -> list[Reading]:
        if 4.0 <= t < 5.0:
            return [r._replace(z=np.full_like(r.z, np.nan if int(t * 100) % 2 else np.inf))
                    for r in readings]  # fmt: skip
        return readings

    r = _hooked(hook, seconds=8.0)
    assert r.exit_status is ExitStatus.COMPLETE
    assert np.isfinite(r.log.estimate).all()
    assert r.rejected["non_finite"] >= 100 + 10 + 20 + 20  # imu, gps, baro, mag in 1 s


@pytest.mark.parametrize("trajectory", ["T2", "T4"])
@pytest.mark.parametrize("variant", [Variant.GEOMETRIC, Variant.DUAL])
def test_laws_fly_on_the_estimate_close_to_truth(trajectory: str, variant: Variant) -> None:
    # Stated margin: flying on the EKF adds at most 0.15 m of RMSE to the truth-fed flight.
    truth = fly(trajectory, variant, PAPER, 0, estimator="truth")
    ekf = fly(trajectory, variant, PAPER, 0, estimator="ekf")
    assert ekf.exit_status is ExitStatus.COMPLETE
    assert ekf.rmse_m < truth.rmse_m + 0.15
    assert ekf.est_pos_rmse_m < 0.15 and ekf.est_att_rmse_deg < 1.5


def _random_filter(rng: np.random.Generator) -> ErrorStateEKF:
    """An EKF at a random nominal state with a random positive-definite covariance."""
    ekf = ErrorStateEKF(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    q = rng.normal(size=4)
    a = rng.normal(size=(15, 15))
    cov = 0.01 * a @ a.T + 1e-3 * np.eye(15)
    ekf.initialize(10.0 * rng.normal(size=3), rng.normal(size=3), q / np.linalg.norm(q),
                   0.01 * rng.normal(size=3), 0.1 * rng.normal(size=3), cov)  # fmt: skip
    return ekf


@pytest.mark.parametrize("seed", range(10))
def test_hot_path_prediction_equals_filterpys(seed: int) -> None:
    # propagate_imu (one compiled call) against filterpy's own predict on the same
    # process model: P = F P F^T + Q with numpy, the nominal by predict_x.
    rng = np.random.default_rng(seed)
    ours = _random_filter(rng)
    ref = copy.deepcopy(ours)
    z = np.concatenate([rng.normal(size=3) + [0.0, 0.0, -9.8], rng.normal(size=3)])
    dt = float(rng.uniform(0.001, 0.02))
    rate = np.zeros(3)
    ours.propagate_imu(z, dt, rate)
    ref._set_q(dt)
    ExtendedKalmanFilter.predict(ref, u=(z[0:3], z[3:6], dt))
    assert np.array_equal(ours.nominal, ref.nominal)
    assert np.abs(ours.P - ref.P).max() <= 1e-12 * np.abs(ref.P).max()
    assert np.abs(ours.P_prior - ref.P_prior).max() <= 1e-12 * np.abs(ref.P).max()
    assert np.allclose(ours.Q, ref.Q, rtol=0.0, atol=0.0)
    assert np.array_equal(rate, z[3:6] - ours.bg)


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("sensor", ["gps", "baro", "mag"])
def test_hot_path_updates_equal_filterpys(seed: int, sensor: str) -> None:
    # update_gps/baro/mag (the model evaluated in one compiled call) against
    # filterpy's own update (Joseph form, numpy inverse) with the same H and h(x),
    # then the same injection into the nominal state.
    rng = np.random.default_rng(seed)
    ours = _random_filter(rng)
    ref = copy.deepcopy(ours)
    if sensor == "gps":
        h, hx, r = ref._h_gps, ref.nominal[0:6].copy(), ref._r_gps
    elif sensor == "baro":
        h, hx, r = ref._h_baro, np.array([-ref.p[2]]), ref._r_baro
    else:
        rot = quat_to_rot(ref.q)
        h = np.zeros((3, 15))
        h[:, 6:9] = rot.T @ hat(ref.mag_ned)
        hx, r = rot.T @ ref.mag_ned, ref._r_mag
    z = hx + 0.5 * np.sqrt(np.diag(r)) * rng.normal(size=hx.size)  # inside the gate
    ExtendedKalmanFilter.update(ref, z.reshape(-1, 1), HJacobian=lambda _x: h,
                                Hx=lambda _x: hx.reshape(-1, 1), R=r)  # fmt: skip
    ref._inject()
    fused = {"gps": ours.update_gps, "mag": ours.update_mag}.get(sensor)
    assert (fused(z) if fused else ours.update_baro(float(z[0]))) is True
    assert ours.stats[sensor].accepted == 1
    scale = np.abs(ref.P).max()
    assert np.abs(ours.P - ref.P).max() <= 1e-12 * scale
    assert np.abs(ours.nominal - ref.nominal).max() <= 1e-12 * np.abs(ref.nominal).max()
    assert np.abs(ours.K - ref.K).max() <= 1e-12 * np.abs(ref.K).max()
    assert not ours.x.any()


def test_the_gates_are_scipys_chi_square_quantiles() -> None:
    from scipy.stats import chi2

    from autopilot.estimation.ekf import chi2_quantile

    for p in (PAPER.estimator.gate_probability, 0.5, 0.99, 0.999999):
        for m in (1, 3, 6):
            assert chi2_quantile(p, m) == float(chi2.ppf(p, m))


def test_filterpys_own_filter_has_no_attribute_ours_lacks() -> None:
    # filterpy's predict and update run on our filter in the tests above: every
    # attribute its constructor sets for the maths is on ours, with the same shape
    ref = ExtendedKalmanFilter(dim_x=15, dim_z=6)
    ours = ErrorStateEKF(MEMS, PAPER.estimator, PAPER.vehicle.gravity_m_s2)
    for name in ("x", "P", "F", "Q", "R", "y", "z", "K", "S", "SI", "_I", "x_prior",
                 "P_prior", "x_post", "P_post"):  # fmt: skip
        assert np.shape(getattr(ours, name)) == np.shape(getattr(ref, name)), name
    assert (ours.dim_x, ours.dim_z) == (ref.dim_x, ref.dim_z)


quaternions = st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).filter(
    lambda v: float(np.linalg.norm(v)) > 0.1
)


@settings(max_examples=200, deadline=None)
@given(a=quaternions, b=quaternions)
def test_rotvec_between_is_scipys(a: list[float], b: list[float]) -> None:
    from scipy.spatial.transform import Rotation

    from autopilot.estimation.estimator import rotvec_between

    qa, qb = np.array(a) / np.linalg.norm(a), np.array(b) / np.linalg.norm(b)
    ours = rotvec_between(qa, qb)
    theirs = (Rotation.from_quat(qa) * Rotation.from_quat(qb).inv()).as_rotvec()
    if abs(np.linalg.norm(theirs) - math.pi) < 1e-6:  # half a turn: either sign is right
        assert np.allclose(np.abs(ours), np.abs(theirs), atol=1e-9)
    else:
        assert np.allclose(ours, theirs, rtol=0.0, atol=1e-12)
