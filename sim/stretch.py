"""The steps of an in-process EKF flight, in one compiled call.

A step of :func:`sim.run.fly` on the EKF is the sensors' readings, the filter's
prediction and updates, the supervisor's indices and decision, the law in charge
and the mixer, and the vehicle's step. Python's cost per step there was the
interpreter's dispatch between compiled kernels, not their maths. Python's sensors
and estimator make step j0's estimate (``given``, from whatever readings it had);
:func:`_stretch` then runs step j0 from its controller on, and the steps after it
whole, calling the very kernels the Python path calls (each decision has one home:
``decide_core``, the sensors' clocks and readings (``baro_alt``, ``body_field``,
``gps_fix``), the filter's updates (``_fuse_timed``, ``mag_model``), the GPS timeout
(``gps_timeout``, ``gps_reset``), ``reference_step``, ``gust_force``, ``step_end``,
:func:`off_course`). It takes a step with the IMU sample alone (four in five at the
default rates), and one with baro and mag readings and maybe a GPS fix that comes out
at once, where each reading is new and finite (else a StuckCheck or the estimator's
test has work to do: those readings go to Python's estimator as made,
:attr:`Stretcher.pending`). It returns at the first step it cannot do exactly as
Python would:

- kind 0: stopped at the start of step j0 + m (nothing of it done; if m > 0 its IMU
  sample was taken, and its other readings when :attr:`Stretcher.pending` holds them);
- kind 1: step j0 + m's prediction done (its estimate in ``ebuf[j0 + m]``), the
  controller part left to Python (a warning cause came or went, a law transition,
  or a non-finite index: the supervisor's history is restored);
- kind 2: step j0 + m's prediction and controller done, the vehicle step left to
  Python (it would touch down: the sensors then read the impact; the rotor thrusts
  are restored). A vehicle resting on the ground stays in the kernel (its next
  sample is an IMU sample as in flight: ``_specific_force`` reads the ground's).

Steps j0 .. j0+m-1 are complete; their log rows are in the buffers. (A flight that
ends, or diverges, at the end of a step whose next readings the kernel had made has
used those sensor samples, which Python would not have taken: nothing reads them.)
:meth:`Stretcher.run` hands each object's arrays over through its own documented
``hand_over`` method and gives the results back through its ``take_back``, so every
object is left as the Python path leaves it: a flight is the same to the bit with the
stretch on or off (``tests/test_stretch.py``). The CPU meters (``autopilot.cputime``)
count the same calls either way. ``SIM_STRETCH=0`` in the environment turns it off
(to time the Python path); flights it cannot take (true state, ``--wire``, a sensor
hook, custom laws, look-ahead or supervisor offsets, NEES) never enter it.
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import numpy as np
from numba import njit

from autopilot.control.types import Command, State, state_of
from autopilot.controller import StepResult, law_and_mix_timed
from autopilot.core import REF_GRID, Actuation, Autopilot, reference_step
from autopilot.cputime import M_CALLS, M_NS, rewind
from autopilot.estimation.ekf import (
    A_BARO,
    A_GPS,
    A_MAG,
    AIDING_RECORD,
    BARO,
    GPS,
    MAG,
    Q_MISSING,
    Q_NONFINITE,
    R_RESETS,
    clear_aiding_record,
    finite_sum,
    fuse_booked,
    gps_reset,
    mag_model,
    predict_q_if_finite,
)
from autopilot.estimation.estimator import Kind, gps_timeout
from autopilot.supervisor import (
    D_CHANGED,
    D_TRANSITION,
    SupervisorOutput,
    decide_timed,
    indices_timed,
)
from sim.sensors import (
    ALL_FOUR,
    FIX_3D,
    IMU_BARO_MAG,
    ONLY_IMU,
    Reading,
    _walk_and_imu_thrusting,
    baro_alt,
    body_field,
    book_aiding,
    book_imu,
    gps_fix,
    readings_dt,
)
from sim.vehicle import _step, resting
from sim.wind import gust_force

if TYPE_CHECKING:
    from sim.world import SimulatedVehicle

#: fly() uses the stretch kernel when True (SIM_STRETCH=0 in the environment starts it
#: False, for benchmarks that time the Python path)
ENABLED = os.environ.get("SIM_STRETCH", "1") != "0"
#: stop reasons counted per kernel call when a dict is put here (diagnostics)
STOPS: dict[str, int] | None = None

REASONS = ("max_steps", "k_end", "t_imu", "q_miss", "nonfinite_imu", "psi_nan",
           "warning_cause", "transition", "touchdown", "next_readings_python",
           "div_check", "flown_n", "aiding_to_python")  # fmt: skip


# f (float64 scalars, in/out)
F_TS, F_TARM, F_TIMU, F_QDT, F_G, F_T0, F_LAM, F_PTH, F_PBACK, F_PSIH, F_PSIM = range(11)
F_D, F_C, F_FMAX, F_VFMAX, F_TAU, F_MASS, F_VG, F_TREL, F_WAMP, F_WFREQ, F_WPH = range(11, 22)
F_IMUN, F_IMUP, F_GPSN, F_BARON, F_MAGN, F_QFRONT, F_LAT, F_LASTT, F_THRUST, F_LIM2 = range(22, 32)
F_BNOISE, F_MNOISE, F_GATE1, F_GATE3, F_AIDT, F_GATE6, F_GSINCE, F_GRESET, F_GPST = range(32, 41)
# n (int64, in/out)
I_BI, I_BSIZE, I_NSTEPS, I_KEND, I_CODE, I_LAW, I_PWAS, I_PSIWAS, I_SUB, I_WIND = range(10)
I_J0, I_JMAX, I_N, I_KIND, I_M, I_QIDX, I_HASZ, I_REASON, I_KLAST, I_QN, I_KSTOP = range(10, 21)
I_NPRED = 21  # out: the predictions made
# in: steps with baro and mag readings may be taken; out: step j0+m's readings are made
# and left to Python (PEND), the steps whose readings the kernel fused (NAID)
I_AIDOK, I_PEND, I_NAID = 22, 23, 24
I_GPSOK, I_NGPS = 25, 26  # in: steps with a GPS fix may be taken; out: fixes fused


#: :func:`step_end`'s bits: the divergence check is due, the flight is flown
END_CHECK, END_DONE = 1, 2


@njit(cache=True)
def off_course(truth: np.ndarray, ref: np.ndarray, limit2: float) -> bool:  # pragma: no cover
    """fly()'s divergence test: the square of the position error of the state ``truth``
    from the reference ``ref`` above ``limit2`` [m^2] (both paths call this compiled
    function: the same arithmetic)."""
    e0, e1, e2 = truth[0] - ref[0], truth[1] - ref[1], truth[2] - ref[2]
    return e0 * e0 + e1 * e1 + e2 * e2 > limit2


@njit(cache=True)
def step_end(k: int, n: int) -> int:  # pragma: no cover - compiled
    """What :func:`sim.run.fly` does at the end of reference step ``k`` of ``n``: the
    divergence check (every tenth step, END_CHECK) and the end of the flight (END_DONE)."""
    out = END_CHECK if k % 10 == 0 else 0
    if k + 1 >= n:
        out |= END_DONE
    return out


@njit(cache=True)
def _new_reading(z: np.ndarray, last: np.ndarray) -> bool:
    """Whether Estimator.step has nothing else to do with a reading ``z`` before its
    update: finite (as its test, a sum) and unlike its sensor's last reading ``last``
    (else its StuckCheck has work to do)."""
    return finite_sum(z) and bool(np.any(z != last))


@njit(cache=True)
def _takes(zb: np.ndarray, zm: np.ndarray, last_b: np.ndarray, last_m: np.ndarray) -> bool:
    """Whether the kernel may fuse a step's baro ``zb`` (1,) and mag ``zm`` (3,) readings
    as Estimator.step would (:func:`_new_reading`, each)."""
    return _new_reading(zb, last_b) and _new_reading(zm, last_m)


@njit(cache=True)
def _stretch(
    f: np.ndarray, n: np.ndarray, nom: np.ndarray, jac: np.ndarray, cov: np.ndarray,
    pprior: np.ndarray, rate: np.ndarray, qcur: np.ndarray, qdts: np.ndarray,
    qdiags: np.ndarray, h: np.ndarray, window: np.ndarray, supc: np.ndarray,
    gains: np.ndarray, trans: np.ndarray, grid: np.ndarray, biases: np.ndarray,
    sig: np.ndarray, buf: np.ndarray, vp: np.ndarray, f_actual: np.ndarray,
    axis: np.ndarray, state0: np.ndarray, z: np.ndarray, tbuf: np.ndarray,
    ebuf: np.ndarray, rbuf: np.ndarray, pbuf: np.ndarray, psibuf: np.ndarray,
    cmd: np.ndarray, moment: np.ndarray, cmeter: np.ndarray, emeter: np.ndarray,
    dc: np.ndarray, tierbuf: np.ndarray, clk: np.ndarray,
    x: np.ndarray, h_baro: np.ndarray, r_baro: np.ndarray, no_hx: np.ndarray,
    h_mag: np.ndarray, r_mag: np.ndarray, hat_mag: np.ndarray, emag: np.ndarray,
    b_s: np.ndarray, b_si: np.ndarray, b_k: np.ndarray, b_y: np.ndarray,
    m_s: np.ndarray, m_si: np.ndarray, m_k: np.ndarray, m_y: np.ndarray,
    smag: np.ndarray, last_b: np.ndarray, last_m: np.ndarray, zb: np.ndarray,
    zm: np.ndarray, rec: np.ndarray, h_gps: np.ndarray, r_gps: np.ndarray,
    g_s: np.ndarray, g_si: np.ndarray, g_k: np.ndarray, g_y: np.ndarray,
    gsig: np.ndarray, last_g: np.ndarray, zg: np.ndarray,
) -> None:  # pragma: no cover - compiled  # fmt: skip
    ts = f[F_TS]
    j = n[I_J0]
    m = 0
    kind = 0
    reason = 0
    q_dt = f[F_QDT]
    qd = qcur
    qidx = -1
    h_save = np.empty(h.size)
    w_save = np.empty(window.size)
    fa_save = np.empty(4)
    force = np.zeros(3)
    force_next = np.zeros(3)
    code = n[I_CODE]
    law = n[I_LAW]
    has_wind = n[I_WIND] != 0
    preds = 0
    aid_ok = n[I_AIDOK] != 0
    gps_ok = n[I_GPSOK] != 0
    aiding = False  # step j's baro and mag readings are made (zb, zm), not yet fused
    gps = False  # and its GPS fix (zg)
    hx = np.empty(3)
    n_aid = 0
    # the updates' kinds as plain int64 (a constant would make fuse_booked compile a
    # literal-typed signature for each, beside the one warm_up loads)
    c_baro, c_mag, c_gps = int(BARO), int(MAG), int(GPS)
    s_baro, s_mag, s_gps = int(A_BARO), int(A_MAG), int(A_GPS)
    while True:
        if j >= n[I_JMAX]:
            reason = 0
            break
        t = j * ts
        k, which = reference_step(t, f[F_TARM], ts, n[I_NSTEPS], n[I_KEND])
        if which != REF_GRID:
            reason = 1
            break
        est = ebuf[j]
        if m > 0:  # (step j0's estimate is given: Python's estimator made it)
            t_imu = f[F_TIMU]
            if not t > t_imu:
                reason = 2
                break
            dt = t - t_imu
            # (a stop leaves the step to Python, which redoes and times it: the meters are
            # put back to what they counted before it, so each step is counted once)
            e_ns, e_calls = emeter[M_NS], emeter[M_CALLS]
            row = predict_q_if_finite(emeter, nom, jac, cov, qd, q_dt, qdts, qdiags, n[I_QN],
                                      z, dt, f[F_G], pprior, rate, est)  # fmt: skip
            if row == Q_MISSING:
                rewind(emeter, e_ns, e_calls)
                reason = 3
                break
            if row == Q_NONFINITE:
                rewind(emeter, e_ns, e_calls)
                reason = 4
                break
            if row >= 0:
                q_dt, qd, qidx = dt, qdiags[row], row
            f[F_TIMU] = t
            preds += 1
            if gps:  # Estimator.step's GPS fix (_fuse_aiding, _gps_timeout)
                fused = fuse_booked(emeter, c_gps, cov, x, nom, h_gps, r_gps, zg, no_hx,
                                     f[F_GATE6], g_s, g_si, g_k, g_y, rec, s_gps)  # fmt: skip
                f[F_GSINCE], reset = gps_timeout(f[F_GSINCE], t, fused, f[F_GRESET])
                if reset:
                    gps_reset(nom, cov, r_gps, zg)
                    rec[R_RESETS] += 1.0
                last_g[:] = zg
                f[F_GPST] = t
                n[I_NGPS] += 1
                gps = False
            if aiding:  # then its baro, then mag reading (their checks passed)
                fuse_booked(emeter, c_baro, cov, x, nom, h_baro, r_baro, zb, no_hx,
                             f[F_GATE1], b_s, b_si, b_k, b_y, rec, s_baro)  # fmt: skip
                mag_model(nom, hat_mag, emag, h_mag, hx)
                fuse_booked(emeter, c_mag, cov, x, nom, h_mag, r_mag, zm, hx, f[F_GATE3],
                             m_s, m_si, m_k, m_y, rec, s_mag)  # fmt: skip
                est[0:10] = nom[0:10]  # Estimator.state(): the rate is the prediction's
                last_b[0] = zb[0]
                last_m[:] = zm
                f[F_AIDT] = t
                n_aid += 1
                aiding = False
        # -- the controller (Autopilot.fly -> FlightController.step), stops are kind 1
        c_ns, c_calls = cmeter[M_NS], cmeter[M_CALLS]
        tc = k * ts
        ref = grid[k]
        h_save[:] = h
        w_save[:] = window
        psi = indices_timed(cmeter, h, window, supc, est, ref, tc - f[F_T0], f[F_LAM])
        if psi != psi:
            rewind(cmeter, c_ns, c_calls)
            kind, reason = 1, 5
            break
        p = h[13]
        dcode = decide_timed(cmeter, dc, p, psi, law, n[I_PWAS] != 0, n[I_PSIWAS] != 0, trans)
        if dcode & (D_CHANGED | D_TRANSITION):
            h[:] = h_save
            window[:] = w_save
            rewind(cmeter, c_ns, c_calls)
            kind, reason = 1, 6 if dcode & D_CHANGED else 7
            break
        tierbuf[j] = dcode & 3
        thrust = law_and_mix_timed(cmeter, code, est, ref, gains, f[F_D], f[F_C], f[F_FMAX],
                                   moment, cmd)  # fmt: skip
        pbuf[j] = p
        psibuf[j] = psi
        # -- the vehicle (SimulatedVehicle.actuate_then_imu), a touchdown is kind 2
        old = state0 if m == 0 else tbuf[j]
        new = tbuf[j + 1]
        fa_save[:] = f_actual
        if has_wind:
            gust_force(f[F_WAMP], f[F_WFREQ], f[F_WPH], axis, t - f[F_TREL], force)
        _step(old, f_actual, cmd, force, vp, ts, n[I_SUB], f[F_VFMAX], f[F_TAU], new)
        # a touchdown: the sensors read its impact (Python's); resting on from rest is
        # not one (Vehicle.stepped: no impact), and its next sample is the kernel's below
        if new[2] >= 0.0 and not resting(old):
            f_actual[:] = fa_save
            kind, reason = 2, 8
            n[I_KSTOP] = k
            f[F_THRUST] = thrust
            break
        tn = (j + 1) * ts
        dtw = readings_dt(clk, tn, f[F_QFRONT], n[I_BI], n[I_BSIZE], ONLY_IMU)
        alone = dtw >= 0.0
        if not alone and aid_ok:  # SensorSuite.sample of an IMU, (GPS,) baro and mag step
            dtw = readings_dt(clk, tn, f[F_QFRONT], n[I_BI], n[I_BSIZE], IMU_BARO_MAG)
            if dtw < 0.0 and gps_ok:
                dtw = readings_dt(clk, tn, f[F_QFRONT], n[I_BI], n[I_BSIZE], ALL_FOUR)
                gps = dtw >= 0.0
            aiding = dtw >= 0.0
        if alone or aiding:
            if has_wind:
                gust_force(f[F_WAMP], f[F_WFREQ], f[F_WPH], axis, tn - f[F_TREL], force_next)
            _walk_and_imu_thrusting(biases, sig, buf, n[I_BI], dtw, new, f_actual, force_next,
                                    f[F_MASS], f[F_VG], True, z)  # fmt: skip
            if alone:
                book_imu(clk, tn)
            else:  # the numbers in SensorSuite.sample's order: IMU, GPS, baro, mag
                bi = n[I_BI] + 13
                if gps:
                    gps_fix(new, gsig, buf[bi : bi + 6], zg)
                    bi += 6
                zb[0] = baro_alt(new, biases[6], f[F_BNOISE], buf[bi])
                body_field(new[6:10], smag, f[F_MNOISE], buf[bi + 1 : bi + 4], zm)
                book_aiding(clk, tn, dtw, gps)
            n[I_BI] += 13 if alone else (23 if gps else 17)
        rbuf[j, :] = f_actual
        m += 1
        j += 1
        n[I_KLAST] = k
        if not (alone or aiding):
            reason = 9
            break
        if aiding and not (_takes(zb, zm, last_b, last_m)
                           and (not gps or _new_reading(zg, last_g))):  # fmt: skip
            reason = 12  # Python's estimator takes these readings (StuckCheck, non-finite)
            break
        ends = step_end(k, n[I_N])
        if ends & END_CHECK and off_course(old, ref, f[F_LIM2]):
            reason = 10
            break
        if ends & END_DONE:
            reason = 11
            break
    n[I_KIND] = kind
    n[I_M] = m
    n[I_REASON] = reason
    n[I_PEND] = 2 if gps else (1 if aiding else 0)
    n[I_NAID] = n_aid
    n[I_QIDX] = qidx
    n[I_NPRED] = preds
    # z holds step j0+m's IMU sample (taken at the end of step j0+m-1), alone
    n[I_HASZ] = 1 if (kind == 0 and reason != 9 and m > 0 and not aiding) else 0
    f[F_QDT] = q_dt


__all__ = [
    "ENABLED",
    "END_CHECK",
    "END_DONE",
    "REASONS",
    "STOPS",
    "Stretcher",
    "off_course",
    "step_end",
]


class Stretcher:
    """One flight's buffers, and the hand-over of its objects to :func:`_stretch` and
    back: each object gives its arrays and figures through its own documented
    ``hand_over`` (or ``imu_hand_over``/``prediction_hand_over``) and takes the results
    back through its ``take_back``; this class reads no private attribute of theirs."""

    def __init__(self, world: SimulatedVehicle, ap: Autopilot, substeps: int, max_steps: int,
                 n: int, logs: tuple[list[Any], ...], limit2: float) -> None:  # fmt: skip
        self.world, self.ap = world, ap
        assert world.sensors is not None and ap.estimator is not None
        self.sens, self.veh = world.sensors, world.vehicle
        self.est, self.ctrl = ap.estimator, ap.controller
        self.ekf, self.sup = self.est.ekf, self.ctrl.supervisor
        self.logs = logs
        self.f = f = np.zeros(44)
        self.n = nn = np.zeros(28, dtype=np.int64)
        self.ts = f[F_TS] = ap.ts
        f[F_LIM2] = limit2  # the divergence test's (off_course)
        self.vp, f[F_VFMAX], f[F_TAU] = self.veh.figures
        f[F_MASS], f[F_VG] = self.veh.mass_kg, self.veh.gravity_m_s2
        wind = world.wind
        nn[I_WIND] = wind is not None
        self.axis = np.zeros(3)
        if wind is not None:
            f[F_WAMP], f[F_WFREQ], f[F_WPH], self.axis = wind.figures()
        nn[I_SUB], nn[I_JMAX], nn[I_N] = substeps, max_steps, n
        rows = max_steps + 2
        self.tbuf, self.ebuf = np.zeros((rows, 13)), np.zeros((rows, 13))
        self.rbuf, self.pbuf, self.psibuf = np.zeros((rows, 4)), np.zeros(rows), np.zeros(rows)
        self.tierbuf = np.zeros(rows, dtype=np.int64)
        self.cmd, self.moment = np.empty(4), np.empty(3)
        self.z = np.empty(6)  # the IMU sample the kernel takes for its next step
        self.off = False  # past the reference's end: no more stretches
        self.k_last = -1
        self.grid = np.zeros((0, 14))
        # a step's baro, mag and GPS readings
        self.zb, self.zm, self.zg = np.empty(1), np.empty(3), np.empty(6)
        self.rec = np.empty(AIDING_RECORD)
        #: the readings of the step after the last run, made and left to Python (or None)
        self.pending: list[Reading] | None = None

    def run(
        self, j: int, given: np.ndarray
    ) -> tuple[int, int, np.ndarray | None, Actuation | None]:
        """Steps from j's controller on, on its estimate ``given`` (13,), which the
        estimator made from its readings; (m complete steps, kind, the IMU sample of
        step j + m or None, the kind-2 Actuation or None). Commits every object and the
        m steps' log rows."""
        f, nn, ap, est, ekf, sup, sens, veh, ctrl = (self.f, self.n, self.ap, self.est,
            self.ekf, self.sup, self.sens, self.veh, self.ctrl)  # fmt: skip
        fused = ctrl.hand_over()
        t_imu, rate = est.imu_hand_over()
        if fused is None or t_imu is None or self.world.t_release is None:
            return 0, 0, None, None  # (fly() tests these first: never)
        code, gains, f[F_D], f[F_C], f[F_FMAX] = fused
        f[F_TARM], nn[I_NSTEPS], nn[I_KEND], self.grid = ap.hand_over()
        f[F_TIMU] = t_imu
        pred = ekf.prediction_hand_over()
        f[F_QDT], f[F_G], nn[I_QN] = pred.q_dt, pred.g, pred.q_rows
        sh = sup.hand_over()
        f[F_LAM], f[F_T0] = sh.decay_lambda, sh.t0
        nn[I_LAW], nn[I_PWAS], nn[I_PSIWAS] = sh.law, sh.p_was, sh.psi_was
        f[F_TREL] = self.world.t_release
        clocks, f[F_QFRONT], nn[I_BI], nn[I_BSIZE] = sens.imu_hand_over()
        biases, sig, buf = sens.noise_block()
        f[F_BNOISE], f[F_MNOISE], smag, gsig, gps_on = sens.aiding_hand_over()
        aid = ekf.aiding_hand_over()
        f[F_GATE1], f[F_GATE3], f[F_GATE6] = aid.gate_1, aid.gate_3, aid.gate_6
        f[F_GSINCE], f[F_GRESET] = est.gps_hand_over()
        checks = est.stuck[Kind.BARO], est.stuck[Kind.MAG], est.stuck[Kind.GPS]
        (last_b, b_stuck), (last_m, m_stuck) = checks[0].hand_over(1), checks[1].hand_over(3)
        last_g, g_stuck = checks[2].hand_over(6)
        nn[I_AIDOK] = not (b_stuck or m_stuck)
        nn[I_GPSOK] = gps_on and not g_stuck
        nn[I_NGPS] = 0
        rec = self.rec
        clear_aiding_record(rec)
        nn[I_CODE] = code
        nn[I_J0] = j
        self.ebuf[j] = given
        state0 = veh.state
        _stretch(f, nn, pred.nominal, pred.jacobian, pred.covariance, pred.covariance_prior,
                 rate, pred.q_now, pred.q_dts, pred.q_diags, sh.h, sh.window, sh.proactive,
                 gains, sh.table, self.grid, biases, sig, buf, self.vp, veh.rotor_thrusts,
                 self.axis, state0, self.z, self.tbuf, self.ebuf, self.rbuf, self.pbuf,
                 self.psibuf, self.cmd, self.moment, ctrl.meter, ekf.meter, sh.thresholds,
                 self.tierbuf, clocks, aid.x, aid.h_baro, aid.r_baro, aid.no_hx, aid.h_mag,
                 aid.r_mag, aid.hat_mag, aid.mag_ned, aid.baro_s, aid.baro_si, aid.baro_k,
                 aid.baro_y, aid.mag_s, aid.mag_si, aid.mag_k, aid.mag_y, smag, last_b,
                 last_m, self.zb, self.zm, rec, aid.h_gps, aid.r_gps, aid.gps_s, aid.gps_si,
                 aid.gps_k, aid.gps_y, gsig, last_g, self.zg)  # fmt: skip
        m, kind = int(nn[I_M]), int(nn[I_KIND])
        if nn[I_NAID]:  # the last readings each sensor's check took, and the updates
            t_aid = float(f[F_AIDT])
            checks[0].took(last_b.tolist(), t_aid)
            checks[1].took(last_m.tolist(), t_aid)
            if nn[I_NGPS]:
                checks[2].took(last_g.tolist(), float(f[F_GPST]))
                est.gps_take_back(float(f[F_GSINCE]))
            ekf.fusions_take_back(rec)
        self.pending = None
        if nn[I_PEND]:  # step j + m's readings, as SensorSuite.sample gives them
            t_next = (j + m) * self.ts
            pending = [Reading("imu", t_next, self.z.copy())]
            if nn[I_PEND] == 2:
                pending.append(Reading("gps", t_next, self.zg.copy(), FIX_3D,
                                       sens.prm.gps_satellites))  # fmt: skip
            pending += [Reading("baro", t_next, self.zb.copy()),
                        Reading("mag", t_next, self.zm.copy())]  # fmt: skip
            self.pending = pending
        if STOPS is not None:
            r = REASONS[nn[I_REASON]]
            STOPS[r] = STOPS.get(r, 0) + 1
            if nn[I_PEND]:
                key = "readings_to_python"
                STOPS[key] = STOPS.get(key, 0) + 1
        if nn[I_REASON] <= 1 and m == 0 and kind == 0:
            self.off = True
        sens.imu_take_back(int(nn[I_BI]))
        ts = self.ts
        geo = sh.law == 1
        if m:
            k_last = self.k_last = int(nn[I_KLAST])
            k0 = k_last - m + 1
            state_log, ref_log, rotor_log, law_log, p_log, psi_log, est_log = self.logs
            # blocks of rows (sim.run._Logs.blocks): one entry per call
            state_log.append(state0)
            if m > 1:
                state_log.append(self.tbuf[j + 1 : j + m])
            ref_log.append(self.grid[k0 : k_last + 1])
            rotor_log.append(self.rbuf[j : j + m])
            law_log.extend([geo] * m)
            p_log.extend(self.pbuf[j : j + m].tolist())
            psi_log.extend(self.psibuf[j : j + m].tolist())
            est_log.append(self.ebuf[j : j + m])
            veh.stepped(state0 if m == 1 else self.tbuf[j + m - 1], self.tbuf[j + m], ts)
            last = j + m - 1
            self._took_controller(last, k_last, None if kind else state_of(self.ebuf[last]))
        if nn[I_NPRED]:
            est.imu_take_back(float(f[F_TIMU]))
            ekf.take_back(int(nn[I_QIDX]), float(f[F_QDT]))
        act = None
        if kind:
            ap.estimate = state_of(self.ebuf[j + m])
        if kind == 2:  # the controller of step j + m done: Autopilot.fly's and step's ends
            out = self._took_controller(j + m, int(nn[I_KSTOP]), None)
            rotors = self.cmd.copy()
            cmd = Command(float(f[F_THRUST]), self.moment.copy(), ctrl.law_name())
            act = Actuation(True, rotors, StepResult(rotors, cmd, out))
        z = self.z.copy() if nn[I_HASZ] else None
        return m, kind, z, act

    def _took_controller(self, row: int, k: int, estimate: State | None) -> SupervisorOutput:
        """Book the controller step the kernel ran on reference step ``k`` (its indices and
        tier at buffer row ``row``) as :meth:`Autopilot.fly` leaves it, and the estimate
        now (None: as it is); its supervisor output."""
        out = self.sup.quiet_output(float(self.pbuf[row]), float(self.psibuf[row]),
                                    int(self.tierbuf[row]))  # fmt: skip
        self.ctrl.take_back(k * self.ts, out)
        self.ap.take_back(k, estimate)
        return out
