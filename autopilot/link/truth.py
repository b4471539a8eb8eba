"""Ground truth for ground stations: the vehicle's true state as HIL_STATE_QUATERNION.

A PX4 SITL streams the simulator's true state when a ground station asks for
HIL_STATE_QUATERNION (SET_MESSAGE_INTERVAL, REQUEST_MESSAGE; MAVSDK's
``Telemetry.set_rate_ground_truth`` and ``ground_truth()``). Ours is the one
the vehicle already sends the autopilot (:mod:`mavcontract.hil`: every
``TRUTH_PERIOD_US`` of sim time, 10 Hz): it is forwarded as it came, field
for field (quaternion body FRD to NED, rates [rad/s] FRD, lat/lon [degE7],
alt [mm AMSL], vx/vy/vz [cm/s] NED), never the estimate.

The stream is off by default (as on PX4's normal link). Asked faster than
the vehicle samples it, it goes out at the vehicle's rate: like a PX4
stream, a sample is sent once, when it is new, never repeated to make up a
rate. REQUEST_MESSAGE gets the latest sample whether sent before or not.
"""

from __future__ import annotations

from typing import Any

from mavcontract.udp import mavlink

__all__ = ["GroundTruth"]

_ENC = mavlink.MAVLink(None)
#: the message's fields in encoding order
_FIELDS = ("time_usec", "attitude_quaternion", "rollspeed", "pitchspeed", "yawspeed", "lat", "lon",
           "alt", "vx", "vy", "vz", "ind_airspeed", "true_airspeed", "xacc", "yacc",
           "zacc")  # fmt: skip


class GroundTruth:
    """The latest HIL_STATE_QUATERNION from the vehicle, for the ground-station stream."""

    def __init__(self) -> None:
        self.latest: Any = None  # the vehicle's last HIL_STATE_QUATERNION
        self._sent_us = -1  # time_usec of the last one streamed

    def stream(self) -> list[Any]:
        """The latest sample if it has not been streamed yet (else nothing)."""
        m = self.latest
        if m is None or m.time_usec == self._sent_us:
            return []
        self._sent_us = m.time_usec
        return [self._copy(m)]

    def request(self) -> list[Any]:
        """The latest sample (REQUEST_MESSAGE); nothing before the first."""
        return [] if self.latest is None else [self._copy(self.latest)]

    @staticmethod
    def _copy(m: Any) -> Any:
        """A new message with the same fields, to be packed for a ground link."""
        return _ENC.hil_state_quaternion_encode(*(getattr(m, f) for f in _FIELDS))
