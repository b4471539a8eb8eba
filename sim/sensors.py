"""Sensor models: IMU, GPS, barometer, magnetometer; seeded and deterministic.

Every sensor reads the true vehicle state and returns a :class:`Reading` when
it is due (its own rate). Noise is white per sample plus, where stated, a
bias or drift that random-walks. Frames: world NED, body FRD.

- IMU: specific force f = R^T (a - g e3) + b_a + n_a [m/s^2] and body rate
  w + b_g + n_g [rad/s]; the biases start at a seeded turn-on value and walk.
- GPS: NED position [m] and velocity [m/s] relative to home, white noise,
  optional latency; reports fix type (3 = 3D) and satellites.
- Barometer: altitude above home [m] (= -z) + drift (random walk) + noise.
- Magnetometer: body-frame field R^T m_ned [gauss] + noise.

This module knows only physics: it imports nothing from the autopilot at run
time (the parameters object is duck-typed; its type is named for checkers).
"""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numba import njit

from sim.vehicle import Thrusting, _specific_force, specific_force_of, world_to_body

if TYPE_CHECKING:
    from mavcontract.presets import SensorParams

__all__ = ["Reading", "SensorSuite"]


class Reading(NamedTuple):
    """One sensor sample. ``kind``: "imu" (z = [f(3), w(3)]), "gps" (z = [p(3), v(3)]),
    "baro" (z = [alt]), "mag" (z = [m(3)])."""

    kind: str
    t: float
    z: np.ndarray
    fix_type: int = 0
    satellites: int = 0


_INF = math.inf
FIX_3D = 3  # the fix type of every GPS reading (MAVLink's GPS_FIX_TYPE_3D_FIX)
_new_reading = tuple.__new__  # Reading(...) without its Python-level __new__ (every step)


#: :attr:`SensorSuite.clocks`: the next sample times [s] of the IMU, GPS, barometer and
#: magnetometer (their periods at +4), the last sample's time, the GPS latency [s] and
#: the bias walk's step of the last booking (scratch)
C_IMU, C_GPS, C_BARO, C_MAG, C_LAST, C_LATENCY, C_DT = 0, 1, 2, 3, 8, 9, 10
N_CLOCKS = 11


@njit(cache=True)
def book(clk: np.ndarray, c: int, t: float) -> None:  # pragma: no cover - compiled
    """Book a sample of sensor ``c`` at ``t`` [s]: its next time one period on, realigned
    after a gap instead of bursting."""
    nt = clk[c] + clk[4 + c]
    if nt <= t:
        nt = t + clk[4 + c]
    clk[c] = nt


@njit(cache=True)
def due(clk: np.ndarray, c: int, t: float) -> bool:  # pragma: no cover - compiled
    """Whether sensor ``c`` samples at ``t`` [s] (then booked)."""
    if t + 1e-9 < clk[c]:
        return False
    book(clk, c, t)
    return True


@njit(cache=True)
def walk_dt(clk: np.ndarray, t: float) -> float:  # pragma: no cover - compiled
    """The bias walk's step [s] of a sample at ``t``: since the last one, not negative."""
    dt = t - clk[C_LAST]
    return dt if dt > 0.0 else 0.0


@njit(cache=True)
def due_all(clk: np.ndarray, t: float) -> int:  # pragma: no cover - compiled
    """:meth:`SensorSuite.sample`'s clocks at ``t`` [s]: the walk's step to ``clk[C_DT]``,
    ``t`` booked as the last sample, and each sensor due booked; bit ``c`` set where
    sensor ``c`` is due."""
    clk[C_DT] = walk_dt(clk, t)
    clk[C_LAST] = t
    out = 0
    for c in range(4):
        if due(clk, c, t):
            out |= 1 << c
    return out


@njit(cache=True)
def fix_out(clk: np.ndarray, t: float, t_fix: float) -> bool:  # pragma: no cover - compiled
    """Whether a GPS fix taken at ``t_fix`` [s] comes out of the latency queue at ``t``."""
    return t_fix <= t - clk[C_LATENCY] + 1e-9


#: :func:`readings_dt`'s masks (bit c: sensor c due): the IMU sample alone; with a baro
#: and a mag sample; with a GPS fix too
ONLY_IMU, IMU_BARO_MAG, ALL_FOUR = 1, 1 | 4 | 8, 15


@njit(cache=True)
def readings_dt(clk: np.ndarray, t: float, q_front: float, i: int, block: int,
                mask: int) -> float:  # pragma: no cover - compiled  # fmt: skip
    """-1.0 unless the sensors due at ``t`` [s] are exactly those of ``mask`` (bit c:
    sensor c; :data:`ONLY_IMU`, :data:`IMU_BARO_MAG`, :data:`ALL_FOUR`), a GPS fix comes
    out of the latency queue (whose oldest fix was taken at ``q_front`` [s], inf: empty)
    only when ``mask`` has one, taken now with no latency, and the noise block (used up
    to ``i`` of ``block``) holds their numbers (IMU 13, GPS 6, baro 1, mag 3, in
    :meth:`SensorSuite.sample`'s order); else the walk's step. Changes nothing."""
    e = t + 1e-9
    for c in range(4):
        if (e >= clk[c]) != ((mask >> c) & 1 == 1):
            return -1.0
    gps = mask & 2 != 0
    if gps:
        if clk[C_LATENCY] != 0.0 or q_front != _INF:
            return -1.0
    elif fix_out(clk, t, q_front):
        return -1.0
    need = 13 + (6 if gps else 0) + (1 if mask & 4 else 0) + (3 if mask & 8 else 0)
    if i + need > block:
        return -1.0
    return walk_dt(clk, t)


@njit(cache=True)
def book_aiding(clk: np.ndarray, t: float, dt: float, gps: bool) -> None:  # pragma: no cover
    """Book the IMU, (GPS,) barometer and magnetometer samples at ``t`` [s] that
    :func:`readings_dt` allowed (mask IMU_BARO_MAG or ALL_FOUR), its walk's step ``dt``, as
    :func:`due_all` does."""
    clk[C_DT] = dt
    clk[C_LAST] = t
    book(clk, C_IMU, t)
    if gps:
        book(clk, C_GPS, t)
    book(clk, C_BARO, t)
    book(clk, C_MAG, t)


@njit(cache=True)
def gps_fix(state: np.ndarray, sigma: np.ndarray, n6: np.ndarray, out: np.ndarray) -> None:
    """The GPS fix [m, m/s] to ``out`` (6,): position and velocity NED of ``state`` plus
    ``sigma`` (6,) x ``n6`` (standard normal numbers). Compiled, as :func:`baro_alt`."""
    for i in range(6):
        out[i] = state[i] + n6[i] * sigma[i]


@njit(cache=True)
def baro_alt(state: np.ndarray, drift: float, noise_m: float, n: float) -> float:
    """The barometer's reading [m] above home: -z + drift + noise_m x ``n`` (a standard
    normal number). Compiled: the one formula :meth:`SensorSuite.sample` and
    ``sim.stretch`` use."""
    return -state[2] + drift + noise_m * n


@njit(cache=True)
def body_field(q: np.ndarray, mag_ned: np.ndarray, noise_g: float, n3: np.ndarray,
               out: np.ndarray) -> None:  # pragma: no cover - compiled  # fmt: skip
    """The magnetometer's reading [gauss] to ``out`` (3,): R(q)^T m_ned + noise_g x ``n3``
    (standard normal numbers), FRD. Compiled, as :func:`baro_alt`."""
    m = world_to_body(q) @ mag_ned
    for i in range(3):
        out[i] = m[i] + noise_g * n3[i]


@njit(cache=True)
def book_imu(clk: np.ndarray, t: float) -> None:  # pragma: no cover - compiled
    """Book the IMU sample at ``t`` [s] that :func:`readings_dt` allowed (ONLY_IMU)."""
    clk[C_LAST] = t
    book(clk, C_IMU, t)


@njit(cache=True)
def _walk_and_imu(
    biases: np.ndarray,
    sig: np.ndarray,
    walk: np.ndarray,
    noise: np.ndarray,
    dt: float,
    f: np.ndarray,
    w: np.ndarray,
    imu: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """Random-walk ``biases`` = [b_a(3), b_g(3), baro drift] over ``dt`` and, if
    ``imu``, write the IMU sample [f + b_a + n_a, w + b_g + n_g] to ``out``.
    ``sig`` = [accel walk, gyro walk, baro walk, accel noise, gyro noise]."""
    sq = math.sqrt(dt)
    for i in range(3):
        biases[i] += sig[0] * sq * walk[i]
        biases[3 + i] += sig[1] * sq * walk[3 + i]
    biases[6] += sig[2] * sq * walk[6]
    if imu:
        for i in range(3):
            out[i] = f[i] + biases[i] + sig[3] * noise[i]
            out[3 + i] = w[i] + biases[3 + i] + sig[4] * noise[3 + i]


@njit(cache=True)
def _walk_and_imu_at(
    biases: np.ndarray,
    sig: np.ndarray,
    buf: np.ndarray,
    i: int,
    dt: float,
    f: np.ndarray,
    state: np.ndarray,
    imu: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`_walk_and_imu` with the walk and noise numbers read from ``buf[i:i + 13]``
    (the next 7 and 6 of one block of :class:`_Normals`) and the rate from ``state``."""
    _walk_and_imu(biases, sig, buf[i : i + 7], buf[i + 7 : i + 13], dt, f, state[10:13],
                  imu, out)  # fmt: skip


@njit(cache=True)
def _walk_and_imu_thrusting(
    biases: np.ndarray,
    sig: np.ndarray,
    buf: np.ndarray,
    i: int,
    dt: float,
    state: np.ndarray,
    rotors: np.ndarray,
    f_ext: np.ndarray,
    mass: float,
    g: float,
    imu: bool,
    out: np.ndarray,
) -> None:  # pragma: no cover - compiled
    """:func:`_walk_and_imu_at` with the specific force computed here, from the rotor
    thrusts [N], external force [N], mass [kg] and gravity [m/s^2] (the vehicle's own
    kernel, ``sim.vehicle._specific_force``): one call where there were two."""
    f = np.empty(3)
    _specific_force(state, rotors, f_ext, mass, g, f)
    _walk_and_imu(biases, sig, buf[i : i + 7], buf[i + 7 : i + 13], dt, f, state[10:13],
                  imu, out)  # fmt: skip


class _Normals:
    """Standard normal numbers drawn from one generator in blocks (cheaper than
    a call per sample; the sequence is still fixed by the seed)."""

    def __init__(self, rng: np.random.Generator, block: int = 8192) -> None:
        self._rng, self._block = rng, block
        self._buf = rng.standard_normal(block)
        self._i = 0

    def take(self, n: int) -> np.ndarray:
        if self._i + n > self._block:
            self._buf = self._rng.standard_normal(self._block)
            self._i = 0
        out = self._buf[self._i : self._i + n]
        self._i += n
        return out

    def one(self) -> float:
        """``take(1)[0]``, without the one-number slice."""
        if self._i + 1 > self._block:
            self._buf = self._rng.standard_normal(self._block)
            self._i = 0
        value = self._buf[self._i]
        self._i += 1
        return float(value)


class SensorSuite:
    """All four sensors of one vehicle.

    Parameters
    ----------
    prm : SensorParams
        Rates and noise figures.
    rng : numpy.random.Generator
        The only source of randomness (seed it for repeatable flights).
    """

    def __init__(self, prm: SensorParams, rng: np.random.Generator) -> None:
        self.prm = prm
        self._n = _Normals(rng)
        #: [accel bias FRD (3) m/s^2, gyro bias FRD (3) rad/s, baro drift m]
        self.biases = np.concatenate(
            [
                rng.normal(0.0, prm.accel_bias_init_m_s2, 3),
                rng.normal(0.0, prm.gyro_bias_init_rad_s, 3),
                [0.0],
            ]
        )
        self._sig = np.array(
            [
                prm.accel_bias_walk,
                prm.gyro_bias_walk,
                prm.baro_drift_walk,
                prm.accel_noise_m_s2,
                prm.gyro_noise_rad_s,
            ]
        )
        self._mag_ned = np.asarray(prm.mag_field_ned, dtype=float)
        #: the sensors' clocks (C_IMU ...): compiled code books them (:func:`due_all`)
        self.clocks = np.zeros(N_CLOCKS)
        rates = (prm.imu_rate_hz, prm.gps_rate_hz, prm.baro_rate_hz, prm.mag_rate_hz)
        for c, rate in enumerate(rates):
            self.clocks[4 + c] = 1.0 / rate
        self.clocks[C_LATENCY] = prm.gps_latency_s
        self._gps_queue: deque[tuple[float, np.ndarray]] = deque()
        self.gps_enabled = True  # tests switch it off to simulate a dropout
        self._gps_sigma = np.array(
            [prm.gps_pos_noise_m] * 2 + [prm.gps_alt_noise_m] + [prm.gps_vel_noise_m_s] * 3
        )

    @property
    def accel_bias(self) -> np.ndarray:
        """True accelerometer bias now, FRD [m/s^2]."""
        return self.biases[0:3]

    @property
    def gyro_bias(self) -> np.ndarray:
        """True gyro bias now, FRD [rad/s]."""
        return self.biases[3:6]

    def imu_alone(self, t: float) -> tuple[float, int] | None:
        """If the readings due at ``t`` [s] are the IMU sample alone (most steps of a
        flight), and the noise block holds its 13 numbers: the sample's bias-walk step
        dt [s] and where its numbers start in :meth:`noise_block`, for a caller that
        runs :func:`_walk_and_imu_thrusting` itself (then :meth:`took_imu`). Else
        None. Changes nothing (:func:`readings_dt`)."""
        queue, nb = self._gps_queue, self._n
        dt = readings_dt(self.clocks, t, queue[0][0] if queue else _INF, nb._i, nb._block,
                         ONLY_IMU)  # fmt: skip
        return None if dt < 0.0 else (dt, nb._i)

    def imu_hand_over(self) -> tuple[np.ndarray, float, int, int]:
        """What a compiled caller (``sim.stretch``) needs to make IMU samples itself
        (:func:`readings_dt`, :func:`_walk_and_imu_thrusting`, :func:`book_imu`), beside
        :meth:`noise_block`: the clocks (the array, booked in place), when the latency
        queue's oldest fix was taken (inf: empty), and the noise block's position and
        size. Then :meth:`imu_take_back`."""
        queue, nb = self._gps_queue, self._n
        return self.clocks, queue[0][0] if queue else _INF, nb._i, nb._block

    def imu_take_back(self, i: int) -> None:
        """Book IMU samples a compiled caller made: the noise block's position now."""
        self._n._i = i

    def noise_block(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrays :func:`_walk_and_imu_thrusting` reads and walks: the biases (walked
        in place), the noise figures, and the current block of normal numbers."""
        return self.biases, self._sig, self._n._buf

    def took_imu(self, t: float) -> None:
        """Book the IMU sample at ``t`` [s] whose numbers :meth:`imu_alone` placed, as
        :meth:`sample` books its own (the clock, the block's position, the time)."""
        book_imu(self.clocks, t)
        self._n._i += 13

    def sample(
        self, t: float, state: np.ndarray, specific_force: np.ndarray | Thrusting
    ) -> list[Reading]:
        """Readings due at ``t`` [s] for the true ``state`` (13,) and the body specific
        force [m/s^2] (3,), or what it is made of in flight (:class:`Thrusting`)."""
        prm, normal = self.prm, self._n.take
        clk = self.clocks
        sampled = due_all(clk, t)
        dt = float(clk[C_DT])
        imu_due = sampled & 1 != 0
        z = np.empty(6)
        nb = self._n
        if nb._i + 13 <= nb._block:  # normal(7), normal(6) from one block: the kernel slices
            if isinstance(specific_force, Thrusting):
                f = specific_force
                _walk_and_imu_thrusting(self.biases, self._sig, nb._buf, nb._i, dt, state,
                                        f[0], f[1], f[2], f[3], imu_due, z)  # fmt: skip
            else:
                _walk_and_imu_at(self.biases, self._sig, nb._buf, nb._i, dt, specific_force,
                                 state, imu_due, z)  # fmt: skip
            nb._i += 13
        else:
            if isinstance(specific_force, Thrusting):
                specific_force = specific_force_of(state, specific_force)
            _walk_and_imu(self.biases, self._sig, normal(7), normal(6), dt, specific_force,
                          state[10:13], imu_due, z)  # fmt: skip
        out = [_new_reading(Reading, ("imu", t, z, 0, 0))] if imu_due else []
        # the slower sensors (booked by due_all)
        queue = self._gps_queue
        if sampled & 2:
            fix = np.empty(6)
            gps_fix(state, self._gps_sigma, normal(6), fix)
            queue.append((t, fix))
        while queue and fix_out(clk, t, queue[0][0]):
            t_fix, z = queue.popleft()
            if self.gps_enabled:
                out.append(_new_reading(Reading, ("gps", t_fix, z, FIX_3D, prm.gps_satellites)))
        if not sampled & 12:
            return out
        if sampled & 4:
            alt = baro_alt(state, self.biases[6], prm.baro_noise_m, nb.one())
            out.append(_new_reading(Reading, ("baro", t, np.array([alt]), 0, 0)))
        if sampled & 8:
            m = np.empty(3)
            body_field(state[6:10], self._mag_ned, prm.mag_noise_gauss, normal(3), m)
            out.append(_new_reading(Reading, ("mag", t, m, 0, 0)))
        return out

    def aiding_hand_over(self) -> tuple[float, float, np.ndarray, np.ndarray, bool]:
        """What a compiled caller (``sim.stretch``) needs beside :meth:`imu_hand_over` to
        make a step's GPS, barometer and magnetometer readings itself
        (:func:`readings_dt`, :func:`book_aiding`,
        :func:`gps_fix`, :func:`baro_alt`, :func:`body_field`): the baro noise [m], the
        mag noise [gauss], the field NED [gauss], the GPS noise (6,) (the arrays: read
        only) and whether GPS fixes are sent."""
        prm = self.prm
        return (prm.baro_noise_m, prm.mag_noise_gauss, self._mag_ned, self._gps_sigma,
                self.gps_enabled)  # fmt: skip
