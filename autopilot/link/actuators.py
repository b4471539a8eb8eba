"""DO_SET_ACTUATOR outputs and the ACTUATOR_OUTPUT_STATUS a ground station sees them in.

PX4 maps DO_SET_ACTUATOR's six values to the output functions "Offboard
Actuator Set 1-6" (param7, the set index, 0 for these six). This vehicle has
no payload: the six values drive nothing in the simulation, they are only
kept and reported, so a script that sets an actuator (from a command or a
mission item) can see that the vehicle took it.

ACTUATOR_OUTPUT_STATUS (1 Hz by default), ``active`` = 10 outputs:

======  ==============================================================
output  value
======  ==============================================================
1-4     rotor commands, thrust / rotor maximum (0..1), as flown
5-10    DO_SET_ACTUATOR values 1-6 (-1..1); 0 until one is set
======  ==============================================================

A value NaN leaves its output as it is (the MAVLink definition); one outside
-1..1, or a set index other than 0, is refused (DENIED, with the reason).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from mavcontract.udp import mavlink

__all__ = ["N_ACTUATORS", "N_ROTORS", "ActuatorOutputs"]

M = mavlink
N_ROTORS = 4
N_ACTUATORS = 6  # one DO_SET_ACTUATOR set


class ActuatorOutputs:
    """The six offboard actuator outputs, as last set."""

    def __init__(self) -> None:
        self.values = [0.0] * N_ACTUATORS

    def set(self, values: Sequence[float]) -> str | None:
        """Set the outputs to ``values`` (NaN: unchanged); None if done, else why not."""
        for k, v in enumerate(values[:N_ACTUATORS]):
            if not (math.isnan(v) or -1.0 <= v <= 1.0):
                return f"actuator {k + 1} value {v:g} outside -1..1"
        for k, v in enumerate(values[:N_ACTUATORS]):
            if not math.isnan(v):
                self.values[k] = float(v)
        return None

    def command(self, params: Sequence[float]) -> tuple[int, list[tuple[str, int]]]:
        """DO_SET_ACTUATOR as a command (param1-6 values, param7 set index): (MAV_RESULT,
        STATUSTEXTs)."""
        index = params[6]
        if index != 0.0:
            text = f"actuator set {index:g} refused: only set 0 (outputs 1-6)"
            return M.MAV_RESULT_DENIED, [(text, M.MAV_SEVERITY_WARNING)]
        why = self.set(params[:N_ACTUATORS])
        if why is not None:
            return M.MAV_RESULT_DENIED, [(f"refused: {why}", M.MAV_SEVERITY_WARNING)]
        return M.MAV_RESULT_ACCEPTED, []

    def status(self, mav: Any, t: float, rotors: Sequence[float]) -> Any:
        """ACTUATOR_OUTPUT_STATUS at sim time ``t`` [s]: rotor fractions, then the six."""
        rotor = list(rotors[:N_ROTORS]) + [0.0] * (N_ROTORS - len(rotors[:N_ROTORS]))
        out = rotor + self.values
        return mav.actuator_output_status_encode(int(t * 1e6), len(out),
                                                 out + [0.0] * (32 - len(out)))  # fmt: skip
