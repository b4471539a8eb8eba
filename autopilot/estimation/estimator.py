"""The estimator the flight controller flies on: alignment, then the EKF.

Sensors push timestamped :class:`Measurement` s; :meth:`Estimator.step`
drains the queue each control tick: IMU samples drive the prediction, GPS,
barometer and magnetometer are updates. Before the filter runs it aligns:
``align_s`` seconds of unaccelerated data (at rest, or a straight level
run-in at constant velocity) give roll and pitch (mean specific force), yaw
(tilt-compensated magnetometer), the gyro bias (mean rate) and position and
velocity (GPS). A NaN or inf reading is counted and dropped, never fused, and
so is the reading of a stuck sensor (:mod:`autopilot.estimation.stuck`).
"""

from __future__ import annotations

import enum
import functools
import math
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.control.rotation import euler_to_quat, quat_multiply, quat_to_rot
from autopilot.control.types import State, state_of
from autopilot.estimation.ekf import ErrorStateEKF
from autopilot.estimation.stuck import StuckCheck
from mavcontract.presets import EstimatorParams, SensorParams

__all__ = ["Estimator", "Kind", "Measurement", "align"]


class Kind(enum.Enum):
    """Sensor kinds and the layout of their ``z``."""

    IMU = "imu"  # [specific force FRD (3) m/s^2, body rate FRD (3) rad/s]
    GPS = "gps"  # [position NED (3) m, velocity NED (3) m/s]
    BARO = "baro"  # [altitude above home m]
    MAG = "mag"  # [body field FRD (3) gauss]

    # members are singletons compared by identity: hash them so too (Enum's own
    # __hash__ is a Python call, and the estimator keys a dict by kind per reading)
    __hash__ = object.__hash__


# (module globals: cheaper to read per measurement than the members off their Enum class)
_IMU, _GPS, _BARO, _MAG = Kind.IMU, Kind.GPS, Kind.BARO, Kind.MAG
_new_measurement = tuple.__new__  # Measurement(...) without its Python-level __new__


class Measurement(NamedTuple):
    """A timestamped sensor sample (``t`` [s] on the autopilot clock)."""

    kind: Kind
    t: float
    z: np.ndarray
    fix_type: int = 3


class Alignment(NamedTuple):
    """Initial state from unaccelerated data."""

    p: np.ndarray
    v: np.ndarray
    q: np.ndarray
    gyro_bias: np.ndarray
    mean_force: np.ndarray
    mean_field: np.ndarray


def attitude_from(f: np.ndarray, m: np.ndarray, mag_ned: tuple[float, float, float]) -> np.ndarray:
    """Quaternion from a mean specific force ``f`` (roll, pitch) and a mean body
    field ``m`` (yaw: tilt-compensated, plus the declination of ``mag_ned``)."""
    down = -f / np.linalg.norm(f)  # world down axis seen in the body
    roll = math.atan2(down[1], down[2])
    pitch = math.asin(max(-1.0, min(1.0, -down[0])))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    mx = cp * m[0] + sp * sr * m[1] + sp * cr * m[2]
    my = cr * m[1] - sr * m[2]
    yaw = math.atan2(-my, mx) + math.atan2(mag_ned[1], mag_ned[0])
    return euler_to_quat(roll, pitch, yaw)


def rotvec_between(q: np.ndarray, q0: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] (world frame) of R(q) R(q0)^T, unit scalar-last quaternions
    (scipy's ``(Rotation(q) * Rotation(q0).inv()).as_rotvec()``, without loading
    scipy.spatial into the autopilot's start)."""
    r = quat_multiply(q, np.array([-q0[0], -q0[1], -q0[2], q0[3]]))
    if r[3] < 0.0:
        r = -r  # the shorter way round
    s = math.sqrt(r[0] ** 2 + r[1] ** 2 + r[2] ** 2)
    return r[0:3] * (2.0 * math.atan2(s, r[3]) / s) if s > 0.0 else 2.0 * r[0:3]


def attitude_jacobian(
    f: np.ndarray, m: np.ndarray, mag_ned: tuple[float, float, float]
) -> np.ndarray:
    """d(world rotation vector of :func:`attitude_from`) / d[f, m] (3, 6), central differences."""
    q0 = attitude_from(f, m, mag_ned)
    jac = np.zeros((3, 6))
    for i in range(6):
        step = 1e-6 * (np.linalg.norm(f) if i < 3 else np.linalg.norm(m))
        d = np.zeros(6)
        d[i] = step
        plus = attitude_from(f + d[0:3], m + d[3:6], mag_ned)
        minus = attitude_from(f - d[0:3], m - d[3:6], mag_ned)
        jac[:, i] = (rotvec_between(plus, q0) - rotvec_between(minus, q0)) / (2 * step)
    return jac


def align(
    imu: list[Measurement], mag: list[Measurement], gps: list[Measurement], t_now: float,
    mag_ned: tuple[float, float, float],
) -> Alignment:  # fmt: skip
    """Roll/pitch from the mean specific force, yaw from the tilt-compensated mean
    field (plus declination), gyro bias from the mean rate, position and velocity
    from GPS (every fix moved on to ``t_now`` at the mean velocity, then averaged)."""
    zi = np.array([m.z for m in imu])
    f = zi[:, 0:3].mean(axis=0)
    m = np.array([x.z for x in mag]).mean(axis=0)
    zg = np.array([x.z for x in gps])
    v = zg[:, 3:6].mean(axis=0)
    ages = t_now - np.array([x.t for x in gps])
    p = (zg[:, 0:3] + v * ages[:, None]).mean(axis=0)
    return Alignment(p, v, attitude_from(f, m, mag_ned), zi[:, 3:6].mean(axis=0), f, m)


@njit(cache=True)
def gps_timeout(since: float, t: float, fused: bool, reset_s: float) -> tuple[float, bool]:
    """The GPS timeout's rule on a fix at ``t`` [s] (fused or not): since when GPS is
    rejected [s] from now on (NaN: it is not), and whether to reset onto this fix (after
    ``reset_s`` of rejection). Compiled: the estimator and ``sim.stretch`` both run it."""
    if fused:
        return math.nan, False
    if since != since:
        return t, False
    if t - since >= reset_s:
        return math.nan, True
    return since, False


class Estimator:
    """Alignment followed by the error-state EKF; the laws' view of the vehicle.

    Parameters
    ----------
    sensors : SensorParams
    est : EstimatorParams
    gravity_m_s2 : float
    """

    def __init__(self, sensors: SensorParams, est: EstimatorParams, gravity_m_s2: float) -> None:
        self.ekf = ErrorStateEKF(sensors, est, gravity_m_s2)
        self.sp, self.ep = sensors, est
        self._queue: list[Measurement] = []
        self._collect: dict[Kind, list[Measurement]] = {k: [] for k in Kind}
        self._t_first: float | None = None
        self._t_imu: float | None = None
        self._rate = np.zeros(3)
        self.aligned = False
        self._gps_rejected_since: float | None = None
        self.non_finite = 0  # readings dropped for NaN/inf (all kinds)
        w = est.stuck_window_s
        self.stuck = {
            Kind.GPS: StuckCheck("GPS", w, est.stuck_gps_m, "m"),
            Kind.BARO: StuckCheck("baro", w, est.stuck_baro_m, "m"),
            Kind.MAG: StuckCheck("mag", w, est.stuck_mag_gauss, "G"),
        }
        # each kind's _predicted, made once (not a new lambda per reading)
        self._predict = {k: functools.partial(self._predicted, k) for k in self.stuck}
        self._stuck_news: list[tuple[str, bool, float, str]] = []

    @property
    def queued(self) -> bool:
        """Measurements wait for the next :meth:`step`."""
        return bool(self._queue)

    def imu_hand_over(self) -> tuple[float | None, np.ndarray]:
        """What a compiled caller (``sim.stretch``) needs to run :meth:`step_imu`'s
        prediction itself (with the filter's :meth:`ErrorStateEKF.prediction_hand_over`):
        the last IMU sample's time [s] (None: none yet) and the bias-corrected rate
        (the array itself, written in place). Then :meth:`imu_take_back`."""
        return self._t_imu, self._rate

    def imu_take_back(self, t_imu: float) -> None:
        """Book predictions a compiled caller made, the last on a sample at ``t_imu``."""
        self._t_imu = t_imu

    def push(self, m: Measurement) -> None:
        """Queue a measurement for the next :meth:`step`."""
        self._queue.append(m)

    def push_all(self, ms: list[Measurement]) -> None:
        """Queue measurements, in order, for the next :meth:`step`."""
        self._queue.extend(ms)

    def step(self, t: float, measurements: list[Measurement] | None = None) -> State | None:
        """Drain the queue, then ``measurements`` (as if pushed with :meth:`push_all`);
        return the estimate at ``t`` [s] (``None`` until aligned)."""
        queue, self._queue = self._queue, []
        if measurements:
            queue = queue + measurements if queue else measurements
        imu, ekf = _IMU, self.ekf
        done = None  # the estimate the last prediction wrote, if nothing changed it since
        for m in queue:
            if m.kind is imu and self.aligned and self._t_imu is not None and m.t > self._t_imu:
                # _fuse's usual IMU case, inlined (every step has one), the finiteness
                # test below and the estimate (self.state()) in the prediction's call
                out = np.empty(13)
                if ekf.propagate_imu_if_finite(m.z, m.t - self._t_imu, self._rate, out):
                    self._t_imu, done = m.t, out
                else:
                    self.non_finite += 1
                continue
            # one NaN or inf makes the sum non-finite (plain floats: cheaper than numpy here)
            values = m.z.tolist()
            if not math.isfinite(sum(values)):
                self.non_finite += 1
                if m.kind is not imu:
                    ekf.stats[m.kind.value].non_finite += 1
                continue
            done = None
            if not self.aligned:
                self._gather(m, t)
            elif m.kind is imu:
                self._fuse(m)
            else:  # _fuse's aiding case, on the plain floats already made
                self._fuse_aiding(m, values)
        if not self.aligned:
            return None
        if done is not None:  # only the prediction since: its estimate is the state
            return state_of(done)
        return self.state()

    def step_imu(self, t: float, t_imu: float, z: np.ndarray) -> State | None:
        """:meth:`step` with this step's one measurement an IMU sample ``z`` = [f_m(3)
        m/s^2, w_m(3) rad/s] (FRD) taken at ``t_imu`` [s]: ``step(t, [Measurement(IMU,
        t_imu, z, 0)])`` without the Measurement (most steps of a flight)."""
        if self._queue or not self.aligned or self._t_imu is None or not t_imu > self._t_imu:
            return self.step(t, [_new_measurement(Measurement, (_IMU, t_imu, z, 0))])
        out = np.empty(13)
        if self.ekf.propagate_imu_if_finite(z, t_imu - self._t_imu, self._rate, out):
            self._t_imu = t_imu
            return state_of(out)
        self.non_finite += 1
        return self.state()

    def _gather(self, m: Measurement, t: float) -> None:
        if self._t_first is None:
            self._t_first = m.t
        self._collect[m.kind].append(m)
        c = self._collect
        if (
            m.t - self._t_first >= self.ep.align_s
            and c[Kind.IMU] and c[Kind.MAG] and c[Kind.GPS]
        ):  # fmt: skip
            a = align(c[Kind.IMU], c[Kind.MAG], c[Kind.GPS], t, self.sp.mag_field_ned)
            cov = self._alignment_covariance(a, len(c[Kind.IMU]), len(c[Kind.MAG]),
                                             len(c[Kind.GPS]))  # fmt: skip
            self.ekf.initialize(a.p, a.v, a.q, a.gyro_bias, np.zeros(3), cov)
            self._t_imu = c[Kind.IMU][-1].t
            self._rate = c[Kind.IMU][-1].z[3:6] - a.gyro_bias
            self.aligned = True

    def _alignment_covariance(self, a: Alignment, n_imu: int, n_mag: int, n_gps: int) -> np.ndarray:
        """Covariance (15, 15) of an alignment on this many samples.

        The mean specific force errs by the accelerometer bias (not separable
        from tilt at rest) plus averaged noise, the mean field by averaged noise;
        both reach the attitude through the alignment's Jacobian, and the bias
        part makes the attitude and accelerometer-bias errors correlated (so the
        filter can later tell them apart in flight). Position and velocity:
        averaged GPS noise; gyro bias: averaged rate noise plus its walk.
        """
        sp, ep = self.sp, self.ep
        jac = attitude_jacobian(a.mean_force, a.mean_field, sp.mag_field_ned)
        var_b = sp.accel_bias_init_m_s2**2
        var_in = np.diag([var_b + sp.accel_noise_m_s2**2 / n_imu] * 3
                         + [sp.mag_noise_gauss**2 / n_mag] * 3)  # fmt: skip
        cov = np.zeros((15, 15))
        root = math.sqrt(n_gps)
        sig_pv = [sp.gps_pos_noise_m / root] * 2 + [sp.gps_alt_noise_m / root]
        sig_pv += [sp.gps_vel_noise_m_s / root] * 3
        cov[0:6, 0:6] = np.diag(np.square(sig_pv))
        floor = np.diag([ep.init_att_sigma_rad**2] * 2 + [ep.init_yaw_sigma_rad**2])
        cov[6:9, 6:9] = jac @ var_in @ jac.T + floor
        cov[9:12, 9:12] = (
            np.eye(3) * (sp.gyro_noise_rad_s / math.sqrt(n_imu) + sp.gyro_bias_walk) ** 2
        )
        cov[12:15, 12:15] = np.eye(3) * var_b
        # error convention: true = estimate + error, and the attitude absorbed -bias
        cov[6:9, 12:15] = -jac[:, 0:3] * var_b
        cov[12:15, 6:9] = cov[6:9, 12:15].T
        return cov

    def _fuse(self, m: Measurement) -> None:
        if m.kind is _IMU:
            ekf = self.ekf
            dt = m.t - self._t_imu if self._t_imu is not None else 0.0
            self._t_imu = m.t
            if dt > 0.0:
                ekf.propagate_imu(m.z, dt, self._rate)  # also sets the rate, w_m - b_g
            else:
                self._rate = m.z[3:6] - ekf.bg
        else:
            self._fuse_aiding(m, m.z.tolist())

    def _fuse_aiding(self, m: Measurement, values: list[float]) -> None:
        """Fuse a GPS, baro or mag reading ``m`` unless its sensor is stuck; ``values``
        is ``m.z.tolist()``."""
        if self._stuck(m, values):
            return
        kind, ekf = m.kind, self.ekf
        if kind is _GPS:
            if m.fix_type >= 3:
                self._gps_timeout(m, ekf.update_gps(m.z))
        elif kind is _BARO:
            ekf.update_baro(values[0])  # (float(m.z[0]))
        elif kind is _MAG:
            ekf.update_mag(m.z)

    def _stuck(self, m: Measurement, values: list[float]) -> bool:
        """Whether ``m``'s sensor is stuck (``values`` is ``m.z.tolist()``): its reading
        is then left out, its test ratio is 0 (nothing is tested) and the filter is
        never reset onto it."""
        kind = m.kind
        check = self.stuck[kind]
        stuck = check.update_values(m.t, values, self._predict[kind])
        if check.news:
            self._stuck_news += [(kind.value, *n) for n in check.take()]
        if not stuck:
            return False
        self.ekf.stats[kind.value].test_ratio = 0.0
        if kind is _GPS:
            self._gps_rejected_since = None
        return True

    def _predicted(self, kind: Kind) -> np.ndarray:
        """What the estimate expects ``kind`` to read: GPS position NED [m], baro
        altitude [m], mag body field [gauss]."""
        ekf = self.ekf
        if kind is Kind.GPS:
            return ekf.p.copy()
        if kind is Kind.BARO:
            return -ekf.p[2:3]
        return np.asarray(quat_to_rot(ekf.q).T @ ekf.mag_ned)

    def stuck_news(self) -> list[tuple[str, bool, float, str]]:
        """Sensors found stuck (True) or free again since the last call: (kind, stuck,
        sim time [s] of the first frozen reading or of the new one, what to say)."""
        if not self._stuck_news:
            return []
        news, self._stuck_news = self._stuck_news, []
        return news

    def _gps_timeout(self, m: Measurement, fused: bool) -> None:
        """Reset position and velocity to GPS once it has been rejected for
        ``gps_reset_s``: one unseen jolt (a hard landing the IMU clips) must not leave
        the filter gating out every later fix while it drifts away."""
        since = math.nan if self._gps_rejected_since is None else self._gps_rejected_since
        since, reset = gps_timeout(since, m.t, fused, self.ep.gps_reset_s)
        if reset:
            self.ekf.reset_to_gps(m.z)
        self._gps_rejected_since = None if since != since else since

    def gps_hand_over(self) -> tuple[float, float]:
        """What a compiled caller (``sim.stretch``) needs to run the GPS timeout
        (:func:`gps_timeout`) itself: since when GPS has been rejected [s] (NaN: it
        is not) and ``gps_reset_s``. Then :meth:`gps_take_back`."""
        since = self._gps_rejected_since
        return (math.nan if since is None else since), self.ep.gps_reset_s

    def gps_take_back(self, since: float) -> None:
        """Book the GPS timeout a compiled caller ran: rejected since ``since`` (NaN: not)."""
        self._gps_rejected_since = None if since != since else since

    def state(self) -> State:
        """The current estimate as a :class:`State` (rate = gyro - estimated bias)."""
        out = np.empty(13)
        out[0:10] = self.ekf.nominal[0:10]
        out[10:13] = self._rate
        return state_of(out)  # State(out), without the frozen dataclass's __init__

    @property
    def converged(self) -> bool:
        """Aligned and the attitude uncertainty is under its threshold."""
        return self.aligned and self.ekf.attitude_sigma_rad() < self.ep.converged_att_sigma_rad

    @property
    def healthy(self) -> bool:
        """Converged, finite, and no sensor's last innovation test ratio over the limit."""
        return (
            self.converged
            and self.ekf.finite()
            and all(s.test_ratio <= self.ep.unhealthy_ratio for s in self.ekf.stats.values())
        )

    def rejected(self) -> dict[str, int]:
        """Measurements not fused, by sensor: gated out plus non-finite."""
        return {k: s.rejected + s.non_finite for k, s in self.ekf.stats.items()}
