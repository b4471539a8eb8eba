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


_new_reading = tuple.__new__  # Reading(...) without its Python-level __new__ (every step)


class _Clock:
    """Fires at a fixed rate on a simulation clock."""

    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz
        self.next_t = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 < self.next_t:
            return False
        self.next_t += self.period
        if self.next_t <= t:  # a gap: realign instead of bursting
            self.next_t = t + self.period
        return True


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
        self._imu = _Clock(prm.imu_rate_hz)
        self._gps = _Clock(prm.gps_rate_hz)
        self._baro = _Clock(prm.baro_rate_hz)
        self._mag = _Clock(prm.mag_rate_hz)
        self._gps_queue: deque[tuple[float, np.ndarray]] = deque()
        self._last_t = 0.0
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
        None. Changes nothing: the comparisons of :meth:`sample`, made ahead."""
        if t + 1e-9 < self._imu.next_t or t + 1e-9 >= self._gps.next_t:
            return None  # no IMU sample, or a GPS fix is taken
        if t + 1e-9 >= self._baro.next_t or t + 1e-9 >= self._mag.next_t:
            return None
        queue = self._gps_queue
        if queue and queue[0][0] <= t - self.prm.gps_latency_s + 1e-9:
            return None  # a fix comes out of the latency queue
        nb = self._n
        if nb._i + 13 > nb._block:
            return None
        dt = t - self._last_t
        return (dt if dt > 0.0 else 0.0), nb._i

    def noise_block(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arrays :func:`_walk_and_imu_thrusting` reads and walks: the biases (walked
        in place), the noise figures, and the current block of normal numbers."""
        return self.biases, self._sig, self._n._buf

    def took_imu(self, t: float) -> None:
        """Book the IMU sample at ``t`` [s] whose numbers :meth:`imu_alone` placed, as
        :meth:`sample` books its own (the clock, the block's position, the time)."""
        self._last_t = t
        clock = self._imu
        clock.next_t += clock.period
        if clock.next_t <= t:
            clock.next_t = t + clock.period
        self._n._i += 13

    def sample(
        self, t: float, state: np.ndarray, specific_force: np.ndarray | Thrusting
    ) -> list[Reading]:
        """Readings due at ``t`` [s] for the true ``state`` (13,) and the body specific
        force [m/s^2] (3,), or what it is made of in flight (:class:`Thrusting`)."""
        prm, normal = self.prm, self._n.take
        dt = t - self._last_t
        if not dt > 0.0:  # max(0.0, dt), as a comparison: this runs every step
            dt = 0.0
        self._last_t = t
        clock = self._imu  # clock.due(t), inlined
        imu_due = t + 1e-9 >= clock.next_t
        if imu_due:
            clock.next_t += clock.period
            if clock.next_t <= t:
                clock.next_t = t + clock.period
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
        # the slower sensors, on plain float clocks (each one's _Clock.due, inlined:
        # this runs every step, and they are due on one step in five or ten)
        queue = self._gps_queue
        if t + 1e-9 >= self._gps.next_t and self._gps.due(t):
            noise = normal(6) * self._gps_sigma
            queue.append((t, state[0:6] + noise))
        while queue and queue[0][0] <= t - prm.gps_latency_s + 1e-9:
            t_fix, z = queue.popleft()
            if self.gps_enabled:
                out.append(_new_reading(Reading, ("gps", t_fix, z, 3, prm.gps_satellites)))
        if t + 1e-9 < self._baro.next_t and t + 1e-9 < self._mag.next_t:
            return out
        if self._baro.due(t):
            alt = -state[2] + self.biases[6] + prm.baro_noise_m * nb.one()
            out.append(_new_reading(Reading, ("baro", t, np.array([alt]), 0, 0)))
        if self._mag.due(t):
            m = world_to_body(state[6:10]) @ self._mag_ned + prm.mag_noise_gauss * normal(3)
            out.append(_new_reading(Reading, ("mag", t, m, 0, 0)))
        return out
