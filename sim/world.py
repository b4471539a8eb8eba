"""The simulated vehicle as the autopilot meets it: physics, sensors, wind, launch.

Before the autopilot arms, the vehicle is carried on a straight, level run-in
at its start velocity (like a hand or catapult launch): it passes its start
state at ``run_in_s`` and its sensors read unaccelerated flight, which is what
the estimator aligns on. It is released on the first step the autopilot
reports armed; from then on the rigid-body model flies it. The T3 gust and
other forces are functions of time since release.

This module knows only physics and MAVLink-level facts: it imports nothing
from the autopilot at run time.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numba import njit

from sim.sensors import Reading, SensorSuite, _walk_and_imu_thrusting
from sim.vehicle import (
    STATE_SIZE,
    Airframe,
    Thrusting,
    Vehicle,
    _step,
    as_float_array,
    world_to_body,
)
from sim.wind import Gust

if TYPE_CHECKING:
    from mavcontract.presets import SensorParams

__all__ = ["SimulatedVehicle"]

_new = tuple.__new__  # a NamedTuple without its Python-level __new__ (every step)


@njit(cache=True)
def _step_and_imu(
    old: np.ndarray, f_actual: np.ndarray, f_cmd: np.ndarray, f_ext: np.ndarray,
    p: np.ndarray, dt: float, substeps: int, f_max: float, tau: float, new: np.ndarray,
    biases: np.ndarray, sig: np.ndarray, buf: np.ndarray, i: int, dt_walk: float,
    f_ext_next: np.ndarray, mass: float, g: float, z: np.ndarray,
) -> bool:  # pragma: no cover - compiled  # fmt: skip
    """The vehicle's step (:func:`sim.vehicle._step`, ``old`` to ``new``), then the IMU
    sample of the next step (:func:`sim.sensors._walk_and_imu_thrusting` on ``new``) to
    ``z``, in one call. A step that ends at or below the ground plane (z >= 0) stops
    before the sample: the touchdown check is :meth:`Vehicle.stepped`'s, and the
    sensors then read the impact (False; nothing sensed)."""
    _step(old, f_actual, f_cmd, f_ext, p, dt, substeps, f_max, tau, new)
    if new[2] >= 0.0:
        return False
    _walk_and_imu_thrusting(biases, sig, buf, i, dt_walk, new, f_actual, f_ext_next, mass, g,
                            True, z)  # fmt: skip
    return True


class SimulatedVehicle:
    """Vehicle, sensors and wind, with the launch run-in.

    Parameters
    ----------
    airframe : Airframe
    start : ndarray (13,)
        State at release time ``run_in_s`` (position, velocity, attitude; rates ignored).
    sensors : SensorParams or None
        None: no sensors (truth-fed studies).
    rng : numpy.random.Generator
        Drives the sensor noise.
    run_in_s : float
        Sensor time [s] at which the run-in passes ``start``.
    wind : Gust or None
    """

    def __init__(
        self,
        airframe: Airframe,
        start: np.ndarray,
        sensors: SensorParams | None,
        rng: np.random.Generator,
        run_in_s: float,
        wind: Gust | None,
    ) -> None:
        self.vehicle = Vehicle(airframe, start)
        self.vehicle.rotor_thrusts[:] = airframe.mass_kg * airframe.gravity_m_s2 / 4.0
        self.start = np.array(start, dtype=float)
        self.start[10:13] = 0.0
        self.sensors = SensorSuite(sensors, rng) if sensors is not None else None
        self.run_in_s = run_in_s
        self.wind = wind
        self.t_release: float | None = None
        self._g = airframe.gravity_m_s2
        self._zero = np.zeros(3)
        self._f_level = world_to_body(self.start[6:10]) @ np.array([0.0, 0.0, -self._g])

    @property
    def released(self) -> bool:
        return self.t_release is not None

    def carried_state(self, t: float) -> np.ndarray:
        """The run-in state at sensor time ``t`` [s]."""
        s = self.start.copy()
        p = s[0:3]
        p += s[3:6] * (t - self.run_in_s)  # p + v dt, in place (every step of the run-in)
        return s

    def truth(self, t: float) -> np.ndarray:
        """True state (13,) at sensor time ``t``."""
        return self.vehicle.state if self.released else self.carried_state(t)

    def force(self, t: float) -> np.ndarray:
        """External world-frame force [N] at sensor time ``t``."""
        if self.wind is None or self.t_release is None:
            return self._zero
        return self.wind.force(t - self.t_release)

    def sense(self, t: float) -> list[Reading]:
        """Sensor readings due at sensor time ``t`` [s]."""
        sensors = self.sensors
        if sensors is None:
            return []
        if self.t_release is None:
            return sensors.sample(t, self.carried_state(t), self._f_level)
        vehicle = self.vehicle
        # self.force(t), inlined (every step)
        force = self._zero if self.wind is None else self.wind.force(t - self.t_release)
        if vehicle.impact_m_s2 is not None:  # the step that touched down
            return sensors.sample(t, vehicle.state, vehicle.specific_force(force))
        # in flight (or resting): the sensors' kernel computes Vehicle.specific_force itself
        thrusting = _new(Thrusting, (vehicle.rotor_thrusts, force, vehicle.mass_kg,
                                     vehicle.gravity_m_s2))  # fmt: skip
        return sensors.sample(t, vehicle.state, thrusting)

    def actuate(self, t: float, armed: bool, rotor_thrusts_n: np.ndarray, dt: float,
                substeps: int = 1) -> None:  # fmt: skip
        """Apply the autopilot's answer for the step starting at ``t`` and advance ``dt``."""
        if self.t_release is None:  # not self.released
            if not armed:
                return
            self.t_release = t
            self.vehicle.state = self.carried_state(t)
        # self.force(t), inlined (every step)
        force = self._zero if self.wind is None else self.wind.force(t - self.t_release)
        self.vehicle.step(rotor_thrusts_n, dt, force, substeps)

    def actuate_then_imu(self, t: float, armed: bool, rotor_thrusts_n: np.ndarray, dt: float,
                         substeps: int, t_next: float) -> np.ndarray | None:  # fmt: skip
        """:meth:`actuate`, then :meth:`sense` at ``t_next`` [s] if its readings are the IMU
        sample alone (most steps of a flight): that sample [f_m(3) m/s^2, w_m(3) rad/s]
        FRD, made in one compiled call with the step. None when ``t_next`` has other
        readings, the vehicle is not released, or it reached the ground: nothing was
        sensed then, and :meth:`sense` at ``t_next`` gives the readings."""
        sensors, t0 = self.sensors, self.t_release
        due = None if sensors is None or t0 is None else sensors.imu_alone(t_next)
        if due is None or sensors is None or t0 is None:
            self.actuate(t, armed, rotor_thrusts_n, dt, substeps)
            return None
        dt_walk, i = due
        wind, vehicle = self.wind, self.vehicle
        # self.force(t) and self.force(t_next), inlined
        force = self._zero if wind is None else wind.force(t - t0)
        force_next = self._zero if wind is None else wind.force(t_next - t0)
        biases, sig, buf = sensors.noise_block()
        p, f_max, tau = vehicle.figures
        old, new, z = vehicle.state, np.empty(STATE_SIZE), np.empty(6)
        mass, g = vehicle.mass_kg, vehicle.gravity_m_s2
        sensed = _step_and_imu(old, vehicle.rotor_thrusts, as_float_array(rotor_thrusts_n),
                               force, p, dt, substeps, f_max, tau, new, biases, sig, buf, i,
                               dt_walk, force_next, mass, g, z)  # fmt: skip
        vehicle.stepped(old, new, dt)
        if not sensed:
            return None
        sensors.took_imu(t_next)
        return z
