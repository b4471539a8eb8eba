"""MAV_CMD_INJECT_FAILURE from a ground station, carried out by the simulated vehicle.

As PX4 SITL: the command is refused (COMMAND_ACK DENIED, with a STATUSTEXT
saying why) unless SYS_FAILURE_EN is 1; then it goes on, unchanged, to the
vehicle over the sim link (COMMAND_LONG to ``VEHICLE_COMPONENT_ID``: the
contract is in :mod:`mavcontract.hil`), which makes the failure in its
sensors or motors (:mod:`sim.failures`) and acknowledges it. Only that
acknowledgement is passed on to the ground station: its ACK says whether
the vehicle took the failure (ACCEPTED), does not simulate it (UNSUPPORTED)
or has no such instance (DENIED). No answer from the vehicle within
``REPLY_WALL_S`` of wall time (the vehicle is gone or paused) is FAILED.

A COMMAND_INT carries the same parameters and is relayed as COMMAND_LONG.
Sans-I/O, like :class:`autopilot.link.gcs.GcsLink`: every method returns
``(destination, message)`` pairs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from mavcontract.hil import VEHICLE_COMPONENT_ID
from mavcontract.udp import mavlink

__all__ = ["FailureRelay", "REPLY_WALL_S"]

M = mavlink
REPLY_WALL_S = 2.0  # wall seconds the vehicle has to acknowledge a relayed failure
MAX_PENDING = 8  # relayed requests awaiting the vehicle (the oldest given up beyond)
_ENC = M.MAVLink(None)


@dataclass
class _Pending:
    peer: Any  # where the request came from (the runner's token)
    sender: tuple[int, int]  # its system and component id, for the ACK
    deadline: float  # wall time [s] the vehicle's answer is due by


class FailureRelay:
    """Failure requests from ground stations, relayed to the vehicle and acknowledged.

    Parameters
    ----------
    sim : object
        The destination token of the vehicle link (``autopilot.node.SIM``).
    system_id : int
        The vehicle's MAVLink system (shared with the autopilot).
    """

    def __init__(self, sim: Any, system_id: int) -> None:
        self.sim, self.system_id = sim, system_id
        self._pending: list[_Pending] = []

    def request(self, m: Any, peer: Any, enabled: bool,
                wall: float) -> tuple[list[Any], list[tuple[str, int]]]:  # fmt: skip
        """A ground station's INJECT_FAILURE at wall time ``wall`` [s]: (to send now,
        STATUSTEXTs as (text, severity)). Refused at once when ``enabled``
        (SYS_FAILURE_EN) is false; else relayed, and the ACK follows the vehicle's."""
        sender = (m.get_srcSystem(), m.get_srcComponent())
        if not enabled:
            ack = _ENC.command_ack_encode(M.MAV_CMD_INJECT_FAILURE, M.MAV_RESULT_DENIED, 0, 0,
                                          *sender)  # fmt: skip
            why = ("Failure injection disabled (SYS_FAILURE_EN 0)", M.MAV_SEVERITY_WARNING)
            return [(peer, ack)], [why]
        self._pending.append(_Pending(peer, sender, wall + REPLY_WALL_S))
        while len(self._pending) > MAX_PENDING:
            self._pending.pop(0)
        relayed = _ENC.command_long_encode(
            self.system_id, VEHICLE_COMPONENT_ID, M.MAV_CMD_INJECT_FAILURE, 0,
            float(m.param1), float(m.param2), float(m.param3), 0.0, 0.0, 0.0, 0.0,
        )  # fmt: skip
        return [(self.sim, relayed)], []

    def on_vehicle_ack(self, m: Any) -> list[Any]:
        """The vehicle's COMMAND_ACK: passed on to the oldest request waiting for it."""
        if m.command != M.MAV_CMD_INJECT_FAILURE or not self._pending:
            return []
        p = self._pending.pop(0)
        return [(p.peer, _ENC.command_ack_encode(M.MAV_CMD_INJECT_FAILURE, m.result, 0, 0,
                                                 *p.sender))]  # fmt: skip

    def tick(self, wall: float) -> list[Any]:
        """FAILED to the requests the vehicle did not answer in ``REPLY_WALL_S``."""
        out = []
        for p in list(self._pending):
            if wall >= p.deadline:
                self._pending.remove(p)
                out.append((p.peer, _ENC.command_ack_encode(
                    M.MAV_CMD_INJECT_FAILURE, M.MAV_RESULT_FAILED, 0, 0, *p.sender)))  # fmt: skip
        return out

    def next_wake(self) -> float:
        """Wall time [s] :meth:`tick` next has something to do."""
        return min((p.deadline for p in self._pending), default=math.inf)
