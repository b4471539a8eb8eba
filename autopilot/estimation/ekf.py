"""Error-state EKF with filterpy's :class:`~filterpy.kalman.ExtendedKalmanFilter` maths.

Nominal state (kept outside the filter's ``x``): position p and velocity v
(world NED), attitude q (body->world, scalar-last), gyro bias b_g and
accelerometer bias b_a (body FRD). The filter's ``x`` (15, 1) is the error
state ``[dp, dv, dtheta, db_g, db_a]`` with the attitude error in the world
frame (R_true = (I + [dtheta]x) R); it is zero after every update, once the
correction has been injected into the nominal state.

Prediction, driven by the IMU (specific force f_m, body rate w_m, step dt)::

    w = w_m - b_g,  a = R(q (x) exp(w dt / 2)) (f_m - b_a) + g e3   (mid-step attitude)
    p += v dt + a dt^2 / 2,  v += a dt,  q = q (x) exp(w dt)
    F = I + A dt:  d(dv)/d(dtheta) = -[R f]x,  d(dv)/d(db_a) = -R,  d(dtheta)/d(db_g) = -R

The process noise is the sensors' own figures (white per-sample noise and
bias random walks), so a correctly modelled run should be consistent (NEES).

Updates, filterpy's EKF update (Joseph form) after a chi-square gate on the
Mahalanobis distance of the innovation: GPS position and velocity (6),
barometric altitude (1), magnetometer body field (3, H = R^T [m]x). A
gated-out or non-finite measurement is counted and never touches the filter.

The hot path (``propagate_imu``, ``update_gps/baro/mag``) runs each step as one
compiled call with the measurement model inside it; ``predict`` and ``update``
keep filterpy's interface, and ``tests/test_estimation.py`` checks both hot-path
halves against filterpy's own ``predict`` and ``update`` to 1e-12.

The filter holds filterpy's attributes (``x``, ``P``, ``F``, ``Q``, ``R``, ``y``,
``S``, ``SI``, ``K``, ``z``, the priors and posteriors) without inheriting its
class, so filterpy's own methods run on it in those tests while the autopilot
never imports filterpy: its package loads scipy.stats (about 0.8 s of every
autopilot start) for a log-likelihood we do not use.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from time import perf_counter_ns
from typing import NamedTuple

import numpy as np
from numba import njit
from scipy.special import gammaincinv

from autopilot.control.rotation import hat, quat_to_rot
from autopilot.cputime import charge, charge_since, new_meter, now_ns
from mavcontract.presets import EstimatorParams, SensorParams

__all__ = ["ErrorStateEKF", "SensorStats", "chi2_quantile"]

DIM = 15
P_, V_, TH_, BG_, BA_ = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)


@njit(cache=True)
def _rotvec_quat_into(p0: float, p1: float, p2: float, out: np.ndarray) -> None:  # pragma: no cover
    """:func:`quat_from_rotvec` of [p0, p1, p2] [rad] written to ``out`` (4,): its very
    operations on plain floats, without its temporary arrays."""
    angle = math.sqrt(p0**2 + p1**2 + p2**2)
    if angle < 1e-12:
        o0, o1, o2, o3 = 0.5 * p0, 0.5 * p1, 0.5 * p2, 1.0
    else:
        s = math.sin(0.5 * angle) / angle
        o0, o1, o2 = s * p0, s * p1, s * p2
        o3 = math.cos(0.5 * angle)
    n = math.sqrt(o0**2 + o1**2 + o2**2 + o3**2)
    out[0], out[1], out[2], out[3] = o0 / n, o1 / n, o2 / n, o3 / n


@njit(cache=True)
def _quat_multiply_into(
    ax: float, ay: float, az: float, aw: float, b: np.ndarray, out: np.ndarray
) -> None:  # pragma: no cover - compiled
    """:func:`quat_multiply` of [ax, ay, az, aw] and ``b`` written to ``out`` (4,)."""
    bx, by, bz, bw = b[0], b[1], b[2], b[3]
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz


@njit(cache=True)
def _propagate_nominal(
    nom: np.ndarray, jac: np.ndarray, f_m: np.ndarray, w_m: np.ndarray, dt: float, g: float
) -> None:  # pragma: no cover - compiled
    """In place: the error-state Jacobian ``jac`` at the current nominal, then the
    nominal ``nom`` = [p, v, q, b_g, b_a] (16,) one IMU step on.

    Element by element the operations of ``hat``, ``quat_from_rotvec`` and
    ``quat_multiply`` on arrays, on plain floats instead (fewer temporaries); the
    two rotations of the specific force stay numba's ``@`` (BLAS, as they were)."""
    q = nom[6:10]
    r = quat_to_rot(q)
    f = np.empty(3)
    for i in range(3):
        f[i] = f_m[i] - nom[13 + i]
    rf = r @ f
    jac[:, :] = 0.0
    for i in range(DIM):
        jac[i, i] = 1.0
    for i in range(3):
        jac[i, 3 + i] = dt
        for j in range(3):
            jac[3 + i, 12 + j] = -r[i, j] * dt
            jac[6 + i, 9 + j] = -r[i, j] * dt
    # -hat(rf) dt (hat's zero diagonal included: -0.0 dt, as it was; -(-x) is x exactly)
    jac[3, 6], jac[3, 7], jac[3, 8] = -0.0 * dt, rf[2] * dt, -rf[1] * dt
    jac[4, 6], jac[4, 7], jac[4, 8] = -rf[2] * dt, -0.0 * dt, rf[0] * dt
    jac[5, 6], jac[5, 7], jac[5, 8] = rf[1] * dt, -rf[0] * dt, -0.0 * dt
    # The body turns during the step: rotate the specific force with the
    # mid-step attitude (second order in w dt) rather than the starting one.
    r0, r1, r2 = (w_m[0] - nom[10]) * dt, (w_m[1] - nom[11]) * dt, (w_m[2] - nom[12]) * dt
    qx, qy, qz, qw = q[0], q[1], q[2], q[3]
    turn, q_new = np.empty(4), np.empty(4)
    _rotvec_quat_into(0.5 * r0, 0.5 * r1, 0.5 * r2, turn)
    _quat_multiply_into(qx, qy, qz, qw, turn, q_new)  # the mid-step attitude
    a = quat_to_rot(q_new) @ f
    a[2] += g
    for i in range(3):
        nom[i] += nom[3 + i] * dt + 0.5 * a[i] * dt * dt
        nom[3 + i] += a[i] * dt
    _rotvec_quat_into(r0, r1, r2, turn)
    _quat_multiply_into(qx, qy, qz, qw, turn, q_new)
    nom[6:10] = q_new


@njit(cache=True)
def _mm(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """a @ b by loops, skipping zeros of ``a``: for these small, sparse matrices
    it beats a BLAS call, whose set-up alone costs more than the arithmetic."""
    out = np.empty((a.shape[0], b.shape[1]))
    _mm_into(a, b, out)
    return out


@njit(cache=True)
def _mm_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """:func:`_mm` written to ``out`` (n, m) instead of a new array."""
    n, k = a.shape
    m = b.shape[1]
    out[:, :] = 0.0
    for i in range(n):
        for c in range(k):
            aic = a[i, c]
            if aic != 0.0:
                for j in range(m):
                    out[i, j] += aic * b[c, j]


@njit(cache=True)
def _mm_bt(a: np.ndarray, b: np.ndarray) -> np.ndarray:  # pragma: no cover - compiled
    """a @ b.T by loops, skipping zeros of ``b``: ``_mm(a, b.T.copy())`` without the copy
    and with b's sparsity (the Jacobians F, H and I - K H) rather than a's. Each
    out[i, j] sums its products in the same order (ascending c) as :func:`_mm`; only
    exact-zero products are left out where :func:`_mm` left out others."""
    out = np.empty((a.shape[0], b.shape[0]))
    _mm_bt_into(a, b, out)
    return out


@njit(cache=True)
def _mm_bt_into(a: np.ndarray, b: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover
    """:func:`_mm_bt` written to ``out`` (n, m) instead of a new array."""
    n, k = a.shape
    m = b.shape[0]
    out[:, :] = 0.0
    for j in range(m):
        for c in range(k):
            bjc = b[j, c]
            if bjc != 0.0:
                for i in range(n):
                    out[i, j] += a[i, c] * bjc


@njit(cache=True)
def _inv_into(s: np.ndarray, inv: np.ndarray) -> None:  # pragma: no cover - compiled
    """The inverse of a small symmetric positive-definite matrix ``s`` (Gauss-Jordan,
    pivoting), written to ``inv`` (n, n)."""
    n = s.shape[0]
    a = s.copy()
    inv[:, :] = 0.0
    for i in range(n):
        inv[i, i] = 1.0
    for c in range(n):
        piv = c
        for r in range(c + 1, n):
            if abs(a[r, c]) > abs(a[piv, c]):
                piv = r
        if piv != c:
            for j in range(n):
                a[c, j], a[piv, j] = a[piv, j], a[c, j]
                inv[c, j], inv[piv, j] = inv[piv, j], inv[c, j]
        d = a[c, c]
        for j in range(n):
            a[c, j] /= d
            inv[c, j] /= d
        for r in range(n):
            if r != c and a[r, c] != 0.0:
                f = a[r, c]
                for j in range(n):
                    a[r, j] -= f * a[c, j]
                    inv[r, j] -= f * inv[c, j]


@njit(cache=True)
def _propagate_cov(cov: np.ndarray, jac: np.ndarray, qdiag: np.ndarray) -> None:  # pragma: no cover
    """In place: cov = F cov F^T + diag(qdiag)."""
    _mm_bt_into(_mm(jac, cov), jac, cov)  # (F cov is a new array: cov may be overwritten)
    for i in range(DIM):
        cov[i, i] += qdiag[i]


@njit(cache=True)
def _nonzero_columns_into(
    a: np.ndarray, cols: np.ndarray, count: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Per row of ``a``, the columns of its non-zero entries in ascending order, to
    ``cols[i, :count[i]]`` (``cols`` at least a's shape)."""
    n, k = a.shape
    count[:] = 0
    for i in range(n):
        for c in range(k):
            if a[i, c] != 0.0:
                cols[i, count[i]] = c
                count[i] += 1


@njit(cache=True)
def _mm_bt_transposed_into(
    a: np.ndarray,
    b: np.ndarray,
    out_t: np.ndarray,
    a_t: np.ndarray,
    cols: np.ndarray,
    count: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """``out_t`` (m, n) = (a @ b.T).T, each entry the very sum :func:`_mm_bt` forms
    (products of b's non-zeros, ascending c, from 0.0), with b's row j against the
    rows of a.T held contiguous so the innermost loop runs over a's rows. Work
    arrays: ``a_t`` (k, n) for a.T, ``cols`` and ``count`` for
    :func:`_nonzero_columns_into` of ``b``."""
    n, k = a.shape
    for i in range(n):
        for c in range(k):
            a_t[c, i] = a[i, c]
    _nonzero_columns_into(b, cols, count)
    out_t[:, :] = 0.0
    for j in range(b.shape[0]):
        for t in range(count[j]):
            c = cols[j, t]
            bjc = b[j, c]
            for i in range(n):
                out_t[j, i] += a_t[c, i] * bjc


@njit(cache=True)
def _joseph(
    cov: np.ndarray, k: np.ndarray, h: np.ndarray, r: np.ndarray
) -> None:  # pragma: no cover - compiled
    """In place: cov <- (I - K H) cov (I - K H)^T + K R K^T, the Joseph form.

    To the bit the numbers of ``_mm_bt(_mm(ikh, cov), ikh) + _mm_bt(_mm(k, r), k)``
    with ``ikh = -_mm(k, h)`` plus 1 on the diagonal (:func:`_mm_bt_transposed_into` sums
    each entry as :func:`_mm_bt` does; a * b == b * a and x + y == y + x exactly),
    without _mm_bt's strided innermost loop or a temporary per product (one work
    block holds them all).
    """
    m = h.shape[0]
    work = np.empty((5, DIM, DIM))
    ikh, prod, a_t, x_t, y_t = work[0], work[1], work[2], work[3], work[4]
    cols = np.empty((DIM, DIM), dtype=np.int64)
    count = np.empty(DIM, dtype=np.int64)
    _mm_into(k, h, ikh)
    for i in range(DIM):
        for j in range(DIM):
            ikh[i, j] = -ikh[i, j]
    for i in range(DIM):
        ikh[i, i] += 1.0
    _mm_into(ikh, cov, prod)
    _mm_bt_transposed_into(prod, ikh, x_t, a_t, cols, count)
    kr = np.empty((DIM, m))
    _mm_into(k, r, kr)
    _mm_bt_transposed_into(kr, k, y_t, np.empty((m, DIM)), cols, count)
    for i in range(DIM):
        for j in range(DIM):
            cov[i, j] = x_t[j, i] + y_t[j, i]


@njit(cache=True)
def _update(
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
    """One gated EKF update in place; returns the squared Mahalanobis distance d2.

    S = H P H^T + R and S^-1 go to ``s_out``/``si_out``. If d2 <= ``gate``:
    K = P H^T S^-1 to ``k_out``, x += K y and the Joseph form
    P <- (I-KH) P (I-KH)^T + K R K^T; otherwise P and x are left untouched.
    """
    m = h.shape[0]
    hp = np.empty((m, DIM))
    _mm_into(h, cov, hp)
    _mm_bt_into(hp, h, s_out)
    for i in range(m):
        for j in range(m):
            s_out[i, j] += r[i, j]
    _inv_into(s_out, si_out)
    d2 = float(y @ (si_out @ y))
    if not d2 <= gate:
        return d2
    pht = np.empty((DIM, m))
    _mm_bt_into(cov, h, pht)
    _mm_into(pht, si_out, k_out)
    _joseph(cov, k_out, h, r)
    dx = k_out @ y
    for i in range(DIM):
        x[i, 0] += dx[i]
    return d2


@njit(cache=True)
def _inject(nom: np.ndarray, x: np.ndarray) -> None:  # pragma: no cover - compiled
    """Move the error estimate ``x`` (15, 1) into the nominal state and zero it."""
    for i in range(6):
        nom[i] += x[i, 0]
    turn = np.empty(4)  # quat_from_rotvec(x[6:9]) (x) q, on plain floats
    _rotvec_quat_into(x[6, 0], x[7, 0], x[8, 0], turn)
    _quat_multiply_into(turn[0], turn[1], turn[2], turn[3], nom[6:10], nom[6:10])
    for i in range(6):
        nom[10 + i] += x[9 + i, 0]
    x[:, 0] = 0.0


@njit(cache=True)
def _predict(
    nom: np.ndarray,
    jac: np.ndarray,
    cov: np.ndarray,
    qdiag: np.ndarray,
    z: np.ndarray,
    dt: float,
    g: float,
    cov_prior: np.ndarray,
    rate: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """One whole prediction on an IMU sample ``z`` = [f_m(3), w_m(3)]: the nominal
    and ``jac`` (:func:`_propagate_nominal`), cov = F cov F^T + Q, a copy of it to
    ``cov_prior``, and the bias-corrected body rate w_m - b_g to ``rate`` (3,)."""
    _propagate_nominal(nom, jac, z[0:3], z[3:6], dt, g)
    _propagate_cov(cov, jac, qdiag)
    cov_prior[:, :] = cov
    for i in range(3):
        rate[i] = z[3 + i] - nom[10 + i]


@njit(cache=True)
def finite_sum(z: np.ndarray) -> bool:  # pragma: no cover - compiled
    """The estimator's test of a reading ``z``, ``math.isfinite(sum(z.tolist()))``: the
    plain sum of its values, in order from 0.0, is finite (an overflowing sum is not)."""
    total = 0.0
    for i in range(z.size):
        total += z[i]
    return math.isfinite(total)


@njit(cache=True)
def _predict_if_finite(
    nom: np.ndarray,
    jac: np.ndarray,
    cov: np.ndarray,
    qdiag: np.ndarray,
    z: np.ndarray,
    dt: float,
    g: float,
    cov_prior: np.ndarray,
    rate: np.ndarray,
    state: np.ndarray,
) -> bool:  # pragma: no cover - compiled
    """:func:`_predict` if the IMU sample ``z`` (6,) is finite, else nothing; whether it
    ran. Finite means what the estimator's ``math.isfinite(sum(z.tolist()))`` means: the
    plain sum of the six, in order from 0.0, is finite (an overflowing sum is not).
    After a prediction ``state`` (13,) holds the estimate [p, v, q (the nominal's first
    ten), rate]."""
    if not finite_sum(z):
        return False
    _predict(nom, jac, cov, qdiag, z, dt, g, cov_prior, rate)
    for i in range(10):
        state[i] = nom[i]
    for i in range(3):
        state[10 + i] = rate[i]
    return True


#: the most IMU steps whose Q diagonal an EKF keeps (an irregular IMU clock must not
#: grow the table forever)
Q_TABLE = 64
#: :func:`predict_q_if_finite`'s answers below 0 (0 and up: the table's row it used)
Q_SAME, Q_MISSING, Q_NONFINITE = -1, -2, -3


@njit(cache=True)
def q_index(dts: np.ndarray, n: int, dt: float) -> int:  # pragma: no cover - compiled
    """The row of the IMU step ``dt`` [s] among the first ``n`` of ``dts`` (-1: none)."""
    for i in range(n):
        if dts[i] == dt:
            return i
    return -1


@njit(cache=True)
def predict_q_if_finite(
    meter: np.ndarray,
    nom: np.ndarray,
    jac: np.ndarray,
    cov: np.ndarray,
    q_now: np.ndarray,
    q_dt: float,
    dts: np.ndarray,
    diags: np.ndarray,
    n: int,
    z: np.ndarray,
    dt: float,
    g: float,
    cov_prior: np.ndarray,
    rate: np.ndarray,
    state: np.ndarray,
) -> int:  # pragma: no cover - compiled
    """:func:`_predict_if_finite` with Q's diagonal looked up for ``dt``: ``q_now`` if
    ``dt`` is its step ``q_dt`` (answer Q_SAME), else the table's row (``dts``, ``diags``,
    ``n`` rows filled) of ``dt`` (answer: the row). Q_MISSING: ``dt`` not in the table,
    nothing done; Q_NONFINITE: the sample is not finite, nothing done. Its duration is
    added to ``meter`` (``autopilot.cputime``)."""
    t0 = now_ns(meter)
    row = _predict_q(nom, jac, cov, q_now, q_dt, dts, diags, n, z, dt, g, cov_prior, rate, state)
    charge(meter, t0)
    return row


@njit(cache=True)
def _predict_q(
    nom: np.ndarray, jac: np.ndarray, cov: np.ndarray, q_now: np.ndarray, q_dt: float,
    dts: np.ndarray, diags: np.ndarray, n: int, z: np.ndarray, dt: float, g: float,
    cov_prior: np.ndarray, rate: np.ndarray, state: np.ndarray,
) -> int:  # pragma: no cover - compiled  # fmt: skip
    if dt == q_dt:
        row, qd = Q_SAME, q_now
    else:
        row = q_index(dts, n, dt)
        if row < 0:
            return Q_MISSING
        qd = diags[row]
    if not _predict_if_finite(nom, jac, cov, qd, z, dt, g, cov_prior, rate, state):
        return Q_NONFINITE
    return row


GPS, BARO, MAG = 0, 1, 2  # the ``kind`` of :func:`_fuse_kernel`


@njit(cache=True)
def _fuse_kernel(
    kind: int,
    cov: np.ndarray,
    x: np.ndarray,
    nom: np.ndarray,
    h: np.ndarray,
    r: np.ndarray,
    z: np.ndarray,
    hx: np.ndarray,
    gate: float,
    s_out: np.ndarray,
    si_out: np.ndarray,
    k_out: np.ndarray,
    y: np.ndarray,
) -> tuple[bool, float]:  # pragma: no cover - compiled
    """One gated update of a ``kind`` sensor with the innovation formed here.

    Returns (z finite, d2). A non-finite ``z`` leaves everything untouched. Else
    y = z - h(nominal) goes to ``y``: GPS h = [p, v] (``h`` is [I6 0]), baro
    h = -p_z, mag the given ``hx`` (R^T m_ned, with ``h`` its Jacobian: numpy's
    3x3 products, kept as they were so flights repeat to the bit); then
    :func:`_update`, and if d2 <= ``gate`` the correction is injected into
    ``nom`` (:func:`_inject`).
    """
    for i in range(z.size):
        if not math.isfinite(z[i]):
            return False, 0.0
    if kind == GPS:
        for i in range(6):
            y[i] = z[i] - nom[i]
    elif kind == BARO:
        y[0] = z[0] - (-nom[2])
    else:
        for i in range(z.size):
            y[i] = z[i] - hx[i]
    d2 = _update(cov, x, h, r, y, gate, s_out, si_out, k_out)
    if d2 <= gate:
        _inject(nom, x)
    return True, d2


@njit(cache=True)
def _fuse_timed(
    meter: np.ndarray, kind: int, cov: np.ndarray, x: np.ndarray, nom: np.ndarray,
    h: np.ndarray, r: np.ndarray, z: np.ndarray, hx: np.ndarray, gate: float,
    s_out: np.ndarray, si_out: np.ndarray, k_out: np.ndarray, y: np.ndarray,
) -> tuple[bool, float]:  # pragma: no cover - compiled  # fmt: skip
    """:func:`_fuse_kernel`, its duration added to ``meter`` (``autopilot.cputime``)."""
    t0 = now_ns(meter)
    out = _fuse_kernel(kind, cov, x, nom, h, r, z, hx, gate, s_out, si_out, k_out, y)
    charge(meter, t0)
    return out


@njit(cache=True)
def mag_model(nom: np.ndarray, hat_mag: np.ndarray, mag_ned: np.ndarray, h_mag: np.ndarray,
              hx: np.ndarray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The mag update's model at the nominal attitude ``nom[6:10]``: the attitude block
    of H, R^T hat(m_ned), to ``h_mag[:, 6:9]``, and the field the estimate predicts,
    R^T m_ned [gauss], to ``hx`` (3,). Compiled, so :meth:`ErrorStateEKF.update_mag` and
    ``sim.stretch`` compute it alike."""
    r = quat_to_rot(nom[6:10])
    h_mag[:, 6:9] = np.ascontiguousarray(r.T) @ hat_mag
    for i in range(3):
        hx[i] = r[0, i] * mag_ned[0] + r[1, i] * mag_ned[1] + r[2, i] * mag_ned[2]


@njit(cache=True)
def gps_reset(nom: np.ndarray, cov: np.ndarray, r_gps: np.ndarray, z: np.ndarray) -> None:
    """:meth:`ErrorStateEKF.reset_to_gps`'s state change: position and velocity from the
    GPS sample ``z`` (6,), their covariance its noise ``r_gps``, their correlations 0."""
    nom[0:6] = z
    cov[0:6, :] = 0.0
    cov[:, 0:6] = 0.0
    cov[0:6, 0:6] = r_gps


#: what :meth:`ErrorStateEKF.fusions_take_back` reads: per kind (baro, mag, GPS) the
#: counts of non-finite, rejected and accepted updates and the last test ratio, then the
#: last finite update's d^2, the last accepted one's kind, d^2 and measurement (6), and
#: the GPS resets
AIDING_RECORD = 22
R_D2, R_KIND, R_KD2, R_Z, R_RESETS = 12, 13, 14, 15, 21
AIDING_KINDS = ("baro", "mag", "gps")
A_BARO, A_MAG, A_GPS = range(3)  # their slots in the record (fuse_booked's ``i``)


def clear_aiding_record(rec: np.ndarray) -> None:
    """An :data:`AIDING_RECORD` with nothing booked: no counts, no test ratio or d^2
    (NaN), no accepted kind (-1)."""
    rec[:] = 0.0
    for i in range(len(AIDING_KINDS)):
        rec[4 * i + 3] = math.nan
    rec[R_D2] = math.nan
    rec[R_KIND] = -1.0


@njit(cache=True)
def fuse_booked(
    meter: np.ndarray, code: int, cov: np.ndarray, x: np.ndarray, nom: np.ndarray,
    h: np.ndarray, r: np.ndarray, z: np.ndarray, hx: np.ndarray, gate: float,
    s: np.ndarray, si: np.ndarray, k: np.ndarray, y: np.ndarray, rec: np.ndarray, i: int,
) -> bool:  # pragma: no cover - compiled  # fmt: skip
    """:meth:`ErrorStateEKF._fuse_fast` for a compiled caller (``sim.stretch``), of kind
    ``i`` (0 baro, 1 mag, 2 GPS, :data:`AIDING_KINDS`): the same compiled update, its
    bookkeeping added to ``rec`` (:data:`AIDING_RECORD`, read back by
    :meth:`ErrorStateEKF.fusions_take_back`); whether it was fused."""
    finite, d2 = _fuse_timed(meter, code, cov, x, nom, h, r, z, hx, gate, s, si, k, y)
    b = 4 * i
    if not finite:
        rec[b] += 1.0
        return False
    rec[R_D2] = d2
    rec[b + 3] = d2 / gate
    if not d2 <= gate:
        rec[b + 1] += 1.0
        return False
    rec[b + 2] += 1.0
    rec[R_KIND], rec[R_KD2] = i, d2
    for c in range(z.size):
        rec[R_Z + c] = z[c]
    return True


class AidingHandOver(NamedTuple):
    """:meth:`ErrorStateEKF.aiding_hand_over`."""

    x: np.ndarray
    h_baro: np.ndarray
    r_baro: np.ndarray
    no_hx: np.ndarray
    h_mag: np.ndarray
    r_mag: np.ndarray
    hat_mag: np.ndarray
    mag_ned: np.ndarray
    baro_s: np.ndarray
    baro_si: np.ndarray
    baro_k: np.ndarray
    baro_y: np.ndarray
    mag_s: np.ndarray
    mag_si: np.ndarray
    mag_k: np.ndarray
    mag_y: np.ndarray
    gate_1: float
    gate_3: float
    h_gps: np.ndarray
    r_gps: np.ndarray
    gps_s: np.ndarray
    gps_si: np.ndarray
    gps_k: np.ndarray
    gps_y: np.ndarray
    gate_6: float


class PredictionHandOver(NamedTuple):
    """:meth:`ErrorStateEKF.prediction_hand_over`."""

    nominal: np.ndarray
    jacobian: np.ndarray
    covariance: np.ndarray
    covariance_prior: np.ndarray
    q_now: np.ndarray
    q_dt: float
    q_dts: np.ndarray
    q_diags: np.ndarray
    q_rows: int
    g: float


@dataclass
class SensorStats:
    """Per-sensor bookkeeping of the updates."""

    accepted: int = 0
    rejected: int = 0  # failed the innovation gate
    non_finite: int = 0  # NaN or inf in the measurement
    test_ratio: float = 0.0  # last d^2 / gate (> 1 means rejected)
    resets: int = 0  # states reset to this sensor after a fusion timeout


def chi2_quantile(probability: float, dof: int) -> float:
    """The chi-square quantile: ``scipy.stats.chi2.ppf(probability, dof)``, by the
    same formula scipy uses (without importing scipy.stats)."""
    return float(2.0 * gammaincinv(dof / 2.0, probability))


class ErrorStateEKF:
    """15-state error-state EKF for position, velocity, attitude and IMU biases.

    Parameters
    ----------
    sensors : SensorParams
        Noise figures (the filter's Q and R come from them).
    est : EstimatorParams
        Gate probability and initial uncertainties.
    gravity_m_s2 : float
    """

    def __init__(self, sensors: SensorParams, est: EstimatorParams, gravity_m_s2: float) -> None:
        self._q_matrix: np.ndarray | None = None
        self._q_diag = np.zeros(DIM)
        #: CPU of the compiled predictions and fusions (``autopilot.cputime``)
        self.meter = new_meter()
        # Q's diagonal by IMU step (_q_for): the steps, the diagonals, those rows as arrays
        self._q_dts = np.zeros(Q_TABLE)
        self._q_diags = np.zeros((Q_TABLE, DIM))
        self._q_rows: list[np.ndarray] = []
        # filterpy's ExtendedKalmanFilter(dim_x=15, dim_z=6) attributes, as it sets them
        self.dim_x, self.dim_z = DIM, 6
        self.x = np.zeros((DIM, 1))
        self.P = np.eye(DIM)
        self.F = np.eye(DIM)
        self.Q = np.eye(DIM)
        self.R = np.eye(6)
        self._I = np.eye(DIM)
        self.y = np.zeros((6, 1))
        self.z = np.zeros((6, 1))
        self.K = np.zeros((DIM, 1))
        self.S = np.zeros((6, 6))
        self.SI = np.zeros((6, 6))
        self.x_prior, self.P_prior = self.x.copy(), self.P.copy()
        self.x_post, self.P_post = self.x.copy(), self.P.copy()
        self._mahalanobis = 0.0
        self.sp, self.ep = sensors, est
        self.g = gravity_m_s2
        #: nominal state [p(3), v(3), q(4), b_g(3), b_a(3)]; p, v, q, bg, ba are views
        self.nominal = np.zeros(16)
        self.nominal[9] = 1.0
        self.mag_ned = np.asarray(sensors.mag_field_ned, dtype=float)
        self.stats = {k: SensorStats() for k in ("gps", "baro", "mag")}
        self._gate = {m: chi2_quantile(est.gate_probability, m) for m in (1, 3, 6)}
        self._r_gps = np.diag(
            [sensors.gps_pos_noise_m**2] * 2
            + [sensors.gps_alt_noise_m**2]
            + [sensors.gps_vel_noise_m_s**2] * 3
        )
        self._r_baro = np.array([[sensors.baro_noise_m**2]])
        self._r_mag = np.eye(3) * sensors.mag_noise_gauss**2
        self._h_gps = np.zeros((6, DIM))
        self._h_gps[0:6, 0:6] = np.eye(6)
        self._h_baro = np.zeros((1, DIM))
        self._h_baro[0, 2] = -1.0
        self._q_dt = math.nan
        self._buffers: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._d2 = 0.0
        # the hot path's own buffers: the prior covariance, the mag Jacobian, and
        # per sensor (S, S^-1, K, y) of its size
        self._p_prior = np.zeros((DIM, DIM))
        self._h_mag = np.zeros((3, DIM))
        self._hat_mag = np.zeros((3, 3))  # hat(mag_ned) of the array _hat_of
        self._hat_of: np.ndarray | None = None
        self._no_hx = np.zeros(0)  # GPS and baro form h(nominal) in the kernel
        self._fast: dict[str, tuple[np.ndarray, ...]] = {
            kind: (np.zeros((m, m)), np.zeros((m, m)), np.zeros((DIM, m)), np.zeros(m))
            for kind, m in (("gps", 6), ("baro", 1), ("mag", 3))
        }

    p = property(lambda self: self.nominal[0:3], doc="position NED [m]")
    v = property(lambda self: self.nominal[3:6], doc="velocity NED [m/s]")
    q = property(lambda self: self.nominal[6:10], doc="attitude body->world [x, y, z, w]")
    bg = property(lambda self: self.nominal[10:13], doc="gyro bias FRD [rad/s]")
    ba = property(lambda self: self.nominal[13:16], doc="accelerometer bias FRD [m/s^2]")

    # -- set-up ------------------------------------------------------------
    def initialize(
        self,
        p: np.ndarray,
        v: np.ndarray,
        q: np.ndarray,
        bg: np.ndarray,
        ba: np.ndarray,
        cov: np.ndarray,
    ) -> None:
        """Set the nominal state and the error covariance: (15, 15), or (15,) std deviations."""
        self.nominal = np.concatenate([p, v, q, bg, ba]).astype(float)
        self.x = np.zeros((DIM, 1))
        cov = np.asarray(cov, dtype=float)
        self.P = cov.copy() if cov.ndim == 2 else np.diag(cov**2)

    # -- prediction -------------------------------------------------------
    def predict_x(self, u: tuple[np.ndarray, np.ndarray, float] | None = None) -> None:
        """Propagate the nominal state with one IMU sample ``u = (f_m, w_m, dt)``
        and set ``F`` to the error-state Jacobian at the state it started from.

        The error state ``x`` stays zero (its mean does not move between updates).
        """
        assert u is not None
        f_m, w_m, dt = u
        _propagate_nominal(self.nominal, self.F, f_m, w_m, dt, self.g)

    def predict(self, u: tuple[np.ndarray, np.ndarray, float] | None = None) -> None:
        """filterpy's predict (``predict_x``, then P = F P F^T + Q), compiled.

        Q is the sensors' noise over ``dt``: per-sample accelerometer and gyro
        noise integrated over one step, bias random walks over ``dt``.
        """
        assert u is not None
        dt = u[2]
        if dt != self._q_dt:
            self._set_q(dt)
        self.predict_x(u)
        _propagate_cov(self.P, self.F, self._q_diag)
        self.x_prior = self.x
        self.P_prior = self.P.copy()

    def _set_q(self, dt: float, diag: np.ndarray | None = None) -> None:
        """Q for an IMU step of ``dt`` [s]: its diagonal (``diag`` if already found by
        :meth:`_q_for`), for the kernels; the matrix :attr:`Q` is built only when read."""
        qd = self._q_for(dt) if diag is None else diag
        self._q_diag, self._q_dt, self._q_matrix = qd, dt, None

    def _q_for(self, dt: float) -> np.ndarray:
        """Q's diagonal (15,) for an IMU step of ``dt`` [s]. The IMU's time stamps are
        multiples of its period, so dt changes by an ulp on most steps: each dt's
        diagonal is computed once and kept (a flight sees a handful)."""
        n = len(self._q_rows)
        row = q_index(self._q_dts, n, dt)
        if row >= 0:
            return self._q_rows[row]
        sp = self.sp
        qd = np.zeros(DIM)
        qd[V_] = (sp.accel_noise_m_s2 * dt) ** 2
        qd[TH_] = (sp.gyro_noise_rad_s * dt) ** 2
        qd[BG_] = sp.gyro_bias_walk**2 * dt
        qd[BA_] = sp.accel_bias_walk**2 * dt
        if n < Q_TABLE:
            self._q_dts[n] = dt
            self._q_diags[n] = qd
            qd = self._q_diags[n]
            self._q_rows.append(qd)
        return qd

    def prediction_hand_over(self) -> PredictionHandOver:
        """What a compiled caller (``sim.stretch``) needs to run
        :meth:`propagate_imu_if_finite` itself through :func:`predict_q_if_finite`: the
        arrays it works in place or reads (the arrays themselves), the current Q's
        step, the table's filled rows and gravity. Then :meth:`take_back`."""
        return PredictionHandOver(self.nominal, self.F, self.P, self._p_prior, self._q_diag,
                                  self._q_dt, self._q_dts, self._q_diags, len(self._q_rows),
                                  self.g)  # fmt: skip

    def aiding_hand_over(self) -> AidingHandOver:
        """What a compiled caller (``sim.stretch``) needs to run :meth:`update_baro` and
        :meth:`update_mag` itself (:func:`_fuse_timed`, :func:`mag_model`): the arrays
        (the arrays themselves: the kernel writes the error state, the covariance and
        each kind's work arrays in place) and the two gates. Then
        :meth:`fusions_take_back`."""
        b_s, b_si, b_k, b_y = self._fast["baro"]
        m_s, m_si, m_k, m_y = self._fast["mag"]
        g_s, g_si, g_k, g_y = self._fast["gps"]
        return AidingHandOver(self.x, self._h_baro, self._r_baro, self._no_hx, self._h_mag,
                              self._r_mag, self._mag_hat(), self.mag_ned, b_s, b_si, b_k,
                              b_y, m_s, m_si, m_k, m_y, self._gate[1], self._gate[3],
                              self._h_gps, self._r_gps, g_s, g_si, g_k, g_y,
                              self._gate[6])  # fmt: skip

    def fusions_take_back(self, rec: np.ndarray) -> None:
        """Book baro, mag and GPS updates (and GPS resets) a compiled caller ran, as
        :meth:`_fuse_fast` and :meth:`reset_to_gps` leave the filter; ``rec`` is laid
        out as :data:`AIDING_RECORD` says (a test ratio or d^2 NaN: none finite; the
        accepted kind -1: none)."""
        for i, name in enumerate(AIDING_KINDS):
            st, b = self.stats[name], 4 * i
            st.non_finite += int(rec[b])
            st.rejected += int(rec[b + 1])
            st.accepted += int(rec[b + 2])
            if rec[b + 3] == rec[b + 3]:
                st.test_ratio = float(rec[b + 3])
        self.stats["gps"].resets += int(rec[R_RESETS])
        if rec[R_D2] == rec[R_D2]:
            self._d2 = float(rec[R_D2])
        kind = int(rec[R_KIND])
        if kind >= 0:
            self.S, self.SI, self.K, self.y = self._fast[AIDING_KINDS[kind]]
            size = (1, 3, 6)[kind]
            self.z = rec[R_Z : R_Z + size].copy()
            self._mahalanobis = math.sqrt(float(rec[R_KD2]))
            self.x_post = self.x
            self.P_post = self.P

    def take_back(self, row: int, dt: float) -> None:
        """Book predictions a compiled caller made: the last that took Q from the table
        took row ``row`` (< 0: none did) for step ``dt`` [s]; the prior as
        :meth:`propagate_imu_if_finite` leaves it."""
        if row >= 0:
            self._set_q(dt, self._q_rows[row])
        self.x_prior = self.x
        self.P_prior = self._p_prior

    @property
    def Q(self) -> np.ndarray:  # noqa: N802 - filterpy's name
        """Process noise (15, 15) of the last IMU step: diag of the kernels' Q."""
        if self._q_matrix is None:
            self._q_matrix = np.diag(self._q_diag)
        return self._q_matrix

    @Q.setter
    def Q(self, value: np.ndarray) -> None:  # noqa: N802 - filterpy's name
        self._q_matrix = np.asarray(value, dtype=float)

    def propagate(self, f_m: np.ndarray, w_m: np.ndarray, dt: float) -> None:
        """One prediction step on an IMU sample: specific force [m/s^2], rate [rad/s], dt [s]."""
        self.predict(u=(f_m, w_m, dt))

    def propagate_imu(self, z: np.ndarray, dt: float, rate: np.ndarray) -> None:
        """:meth:`propagate` on an IMU sample ``z`` = [f_m(3), w_m(3)] in one compiled
        call (the estimator's hot path; ``tests/test_estimation.py`` checks it against
        filterpy's ``predict``); writes the bias-corrected body rate [rad/s] to ``rate``.
        ``P_prior`` is a buffer the next prediction overwrites."""
        if dt != self._q_dt:
            self._set_q(dt)
        t0 = perf_counter_ns()
        _predict(self.nominal, self.F, self.P, self._q_diag, z, dt, self.g, self._p_prior, rate)
        charge_since(self.meter, t0)
        self.x_prior = self.x
        self.P_prior = self._p_prior

    def propagate_imu_if_finite(
        self, z: np.ndarray, dt: float, rate: np.ndarray, state: np.ndarray
    ) -> bool:
        """:meth:`propagate_imu` if the sample ``z`` is finite (the plain sum of its six
        numbers is; see :func:`_predict_if_finite`), else nothing at all; whether it ran.
        After a prediction ``state`` (13,) holds [p, v, q, rate] (a State's vector)."""
        row = predict_q_if_finite(self.meter, self.nominal, self.F, self.P, self._q_diag,
                                  self._q_dt, self._q_dts, self._q_diags, len(self._q_rows), z,
                                  dt, self.g, self._p_prior, rate, state)  # fmt: skip
        if row == Q_MISSING:  # a new step: its diagonal computed (and kept), then as above
            qd = self._q_for(dt)
            row = predict_q_if_finite(self.meter, self.nominal, self.F, self.P, qd, dt,
                                      self._q_dts, self._q_diags, len(self._q_rows), z, dt,
                                      self.g, self._p_prior, rate, state)  # fmt: skip
            if row == Q_NONFINITE:
                return False  # a dropped sample leaves Q as it was
            self._set_q(dt, qd)
        elif row == Q_NONFINITE:
            return False
        elif row >= 0:
            self._set_q(dt, self._q_rows[row])
        self.x_prior = self.x
        self.P_prior = self._p_prior
        return True

    # -- updates ----------------------------------------------------------
    def update(
        self,
        z: np.ndarray,
        HJacobian: Callable[..., np.ndarray],
        Hx: Callable[..., np.ndarray],
        R: np.ndarray | None = None,
        args: tuple[object, ...] = (),
        hx_args: tuple[object, ...] = (),
        residual: Callable[[np.ndarray, np.ndarray], np.ndarray] = np.subtract,
        gate: float | None = None,
    ) -> bool:
        """filterpy's EKF update (same arguments and attributes: y, S, SI, K,
        Joseph-form P), compiled, plus an optional chi-square ``gate``: if the
        squared Mahalanobis distance exceeds it nothing changes and it returns
        False. ``z`` and ``Hx`` are flat (m,) here."""
        if R is None:
            R = self.R
        h = HJacobian(self.x, *args)
        y = residual(np.asarray(z, dtype=float), Hx(self.x, *hx_args))
        m = y.size
        if m not in self._buffers:
            self._buffers[m] = (np.zeros((m, m)), np.zeros((m, m)), np.zeros((DIM, m)))
        s, si, k = self._buffers[m]
        t0 = perf_counter_ns()
        d2 = _update(self.P, self.x, h, R, y, math.inf if gate is None else gate, s, si, k)
        charge_since(self.meter, t0)
        self._d2 = d2
        if gate is not None and not d2 <= gate:
            return False
        # The arrays below are reused by the next update of the same size.
        self.S, self.SI, self.K, self.y, self.z = s, si, k, y, z
        self._mahalanobis = math.sqrt(d2)
        self.x_post = self.x
        self.P_post = self.P
        return True

    def update_gps(self, z: np.ndarray) -> bool:
        """GPS NED position [m] and velocity [m/s] (6,); True if fused."""
        return self._fuse_fast("gps", GPS, z, self._h_gps, self._r_gps, self._no_hx)

    def update_baro(self, alt_m: float) -> bool:
        """Barometric altitude above home [m]; True if fused."""
        return self._fuse_fast("baro", BARO, np.array([alt_m]), self._h_baro, self._r_baro,
                               self._no_hx)  # fmt: skip

    def update_mag(self, m_body: np.ndarray) -> bool:
        """Body-frame magnetic field [gauss] (3,); True if fused."""
        hx = np.empty(3)
        mag_model(self.nominal, self._mag_hat(), self.mag_ned, self._h_mag, hx)
        return self._fuse_fast("mag", MAG, m_body, self._h_mag, self._r_mag, hx)

    def _mag_hat(self) -> np.ndarray:
        """hat(mag_ned), made once per field."""
        mag_ned = self.mag_ned
        if self._hat_of is not mag_ned:
            self._hat_mag, self._hat_of = hat(mag_ned), mag_ned
        return self._hat_mag

    def _fuse_fast(self, kind: str, code: int, z: np.ndarray, h: np.ndarray, r: np.ndarray,
                   hx: np.ndarray) -> bool:  # fmt: skip
        """:meth:`_fuse` with the measurement model evaluated in the compiled kernel
        (one call per update; ``tests/test_estimation.py`` checks it against
        filterpy's ``update``). Leaves the same attributes (y, S, SI, K, z)."""
        st = self.stats[kind]
        z = np.asarray(z, dtype=float)
        s, si, k, y = self._fast[kind]
        gate = self._gate[z.size]
        finite, d2 = _fuse_timed(self.meter, code, self.P, self.x, self.nominal, h, r, z, hx,
                                 gate, s, si, k, y)  # fmt: skip
        if not finite:
            st.non_finite += 1
            return False
        self._d2 = d2
        st.test_ratio = d2 / gate
        if not d2 <= gate:
            st.rejected += 1
            return False
        self.S, self.SI, self.K, self.y, self.z = s, si, k, y, z
        self._mahalanobis = math.sqrt(d2)
        self.x_post = self.x
        self.P_post = self.P
        st.accepted += 1
        return True

    def _inject(self) -> None:
        """Move the error estimate into the nominal state and zero it."""
        _inject(self.nominal, self.x)

    def reset_to_gps(self, z: np.ndarray) -> None:
        """Take position and velocity from a GPS sample (6,) with its own uncertainty,
        dropping their correlations (attitude and biases are kept): the recovery
        when GPS has been rejected for too long, as PX4's EKF2 resets on a fusion
        timeout (:func:`gps_reset`)."""
        gps_reset(self.nominal, self.P, self._r_gps, np.asarray(z, dtype=float))
        self.stats["gps"].resets += 1

    # -- outputs ----------------------------------------------------------
    def sigma(self) -> np.ndarray:
        """Standard deviations (15,) of the error state."""
        return np.sqrt(np.maximum(np.diag(self.P), 0.0))

    def attitude_sigma_rad(self) -> float:
        """Largest 1-sigma attitude uncertainty [rad]."""
        return float(self.sigma()[TH_].max())

    def finite(self) -> bool:
        """No NaN or inf in the nominal state or the covariance."""
        return bool(np.isfinite(self.P).all() and np.isfinite(self.nominal).all())
