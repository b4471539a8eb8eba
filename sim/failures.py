"""Failures injected into the simulated vehicle: sensors that stop or freeze, motors off.

What a ground station asks with MAV_CMD_INJECT_FAILURE reaches the vehicle
as the same COMMAND_LONG, relayed by the autopilot over the sim link (the
contract is in :mod:`mavcontract.hil`). As PX4's SITL simulators do, the
failure is made where the measurement is made, so the autopilot meets it
only through what the sensors report:

=========  ===============================  =====================================
unit       type                             what the vehicle then sends / does
=========  ===============================  =====================================
GPS        OFF                              no HIL_GPS at all
GPS        STUCK                            HIL_GPS keeps the fix of the moment of
                                            injection (new time stamps)
baro       OFF / STUCK                      HIL_SENSOR without the baro bits /
                                            with the altitude of that moment
mag        OFF / STUCK                      HIL_SENSOR without the mag bits /
                                            with the field of that moment
motor      OFF (param3: rotor 1-4, 0 all)   that rotor gives no thrust, whatever
                                            HIL_ACTUATOR_CONTROLS asks
any above  OK                               back to normal
=========  ===============================  =====================================

Other failure types PX4 knows (GARBAGE, WRONG, SLOW, DELAYED, INTERMITTENT)
and other units (gyro, accel, battery, ...) are answered UNSUPPORTED: the
autopilot's ACK says so, and nothing changes. An instance other than 0 or 1
for a sensor (the vehicle has one of each) is DENIED.

No I/O: :meth:`Failures.command` takes the COMMAND_LONG's parameters and
returns the MAV_RESULT and a line to print; :meth:`Failures.readings` and
:meth:`Failures.rotors` apply what is active to one step.
"""

from __future__ import annotations

import numpy as np

from mavcontract.udp import mavlink
from sim.sensors import Reading

__all__ = ["Failures"]

M = mavlink
#: failure unit -> the sensor kind it stops (sim.sensors.Reading.kind)
SENSOR_OF_UNIT = {
    M.FAILURE_UNIT_SENSOR_GPS: "gps",
    M.FAILURE_UNIT_SENSOR_BARO: "baro",
    M.FAILURE_UNIT_SENSOR_MAG: "mag",
}
TYPE_NAMES = {M.FAILURE_TYPE_OK: "ok", M.FAILURE_TYPE_OFF: "off", M.FAILURE_TYPE_STUCK: "stuck"}
ROTORS = 4


class Failures:
    """The failures active in one vehicle (none at start)."""

    def __init__(self) -> None:
        #: sensor kind -> "off" | "stuck" (absent: working)
        self.sensors: dict[str, str] = {}
        self._frozen: dict[str, np.ndarray] = {}  # stuck sensor -> the value it repeats
        self.motors_off = np.zeros(ROTORS, dtype=bool)
        self._any_motor_off = False  # motors_off.any(), kept: rotors() runs every step

    @property
    def active(self) -> bool:
        return bool(self.sensors) or bool(self.motors_off.any())

    def command(self, unit: float, kind: float, instance: float) -> tuple[int, str]:
        """MAV_CMD_INJECT_FAILURE (param1 unit, param2 type, param3 instance):
        (MAV_RESULT, what was done, for the vehicle's console)."""
        u, k, n = _whole(unit), _whole(kind), _whole(instance)
        if k not in TYPE_NAMES:
            return M.MAV_RESULT_UNSUPPORTED, f"failure type {k} not simulated"
        name = TYPE_NAMES[k]
        if u == M.FAILURE_UNIT_SYSTEM_MOTOR:
            if k == M.FAILURE_TYPE_STUCK:
                return M.MAV_RESULT_UNSUPPORTED, "stuck motors not simulated"
            if not 0 <= n <= ROTORS:
                return M.MAV_RESULT_DENIED, f"no rotor {n}"
            which = slice(None) if n == 0 else slice(n - 1, n)
            self.motors_off[which] = k == M.FAILURE_TYPE_OFF
            self._any_motor_off = bool(self.motors_off.any())
            return M.MAV_RESULT_ACCEPTED, f"motor {n or 'all'} {name}"
        sensor = SENSOR_OF_UNIT.get(u)
        if sensor is None:
            return M.MAV_RESULT_UNSUPPORTED, f"failure unit {u} not simulated"
        if n not in (0, 1):
            return M.MAV_RESULT_DENIED, f"no {sensor} {n} (there is one)"
        self._frozen.pop(sensor, None)
        if k == M.FAILURE_TYPE_OK:
            self.sensors.pop(sensor, None)
        else:
            self.sensors[sensor] = name
        return M.MAV_RESULT_ACCEPTED, f"{sensor} {name}"

    def readings(self, readings: list[Reading]) -> list[Reading]:
        """One step's readings as the failed sensors report them: an OFF sensor's
        dropped, a STUCK one's value replaced by its first reading since the failure."""
        out = []
        for r in readings:
            mode = self.sensors.get(r.kind)
            if mode == "off":
                continue
            if mode == "stuck":
                frozen = self._frozen.setdefault(r.kind, r.z.copy())
                r = r._replace(z=frozen.copy())
            out.append(r)
        return out

    def rotors(self, thrusts_n: np.ndarray) -> np.ndarray:
        """Rotor thrusts [N] (4,) with the failed motors at 0."""
        if self._any_motor_off:
            thrusts_n = np.where(self.motors_off, 0.0, thrusts_n)
        return thrusts_n


def _whole(value: float) -> int:
    """A command parameter as a whole number (-1 for NaN, inf or a fraction)."""
    v = float(value)
    return int(v) if v == v and abs(v) < 2**31 and v == int(v) else -1
