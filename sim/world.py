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

from sim.sensors import Reading, SensorSuite
from sim.vehicle import Airframe, Thrusting, Vehicle, world_to_body
from sim.wind import Gust

if TYPE_CHECKING:
    from mavcontract.presets import SensorParams

__all__ = ["SimulatedVehicle"]

_new = tuple.__new__  # a NamedTuple without its Python-level __new__ (every step)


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
