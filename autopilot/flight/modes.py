"""Flight modes as a table: which request takes which mode to which, and their PX4 codes.

A request is what a ground station asks (a command or a mode change) or what
the flight itself reports (``done``: the mode's reference is flown out;
``landed``). ``next_mode(current, request)`` is a pure lookup; a request
with no entry is refused (the caller answers DENIED and says why).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

from mavcontract.modes import MODES as PX4_NAMES
from mavcontract.modes import PX4Mode

__all__ = ["MODE_OF_REQUEST", "PX4_MODES", "TRANSITIONS", "Mode", "Request", "next_mode"]


class Mode(enum.Enum):
    STANDBY = "standby"  # on the ground (armed or not)
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"
    REFERENCE = "reference"  # a named reference flown on its own (tests, SITL demos)
    OFFBOARD = "offboard"  # streamed setpoints (autopilot.flight.offboard)


class Request(enum.Enum):
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"
    OFFBOARD = "offboard"
    DONE = "done"  # the mode's reference is complete
    LANDED = "landed"


_AIRBORNE = (Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND, Mode.REFERENCE,
             Mode.OFFBOARD)  # fmt: skip

TRANSITIONS: Mapping[tuple[Mode, Request], Mode] = {
    (Mode.STANDBY, Request.TAKEOFF): Mode.TAKEOFF,
    (Mode.STANDBY, Request.MISSION): Mode.MISSION,  # a mission starts with its takeoff
    **{(m, Request.HOLD): Mode.HOLD for m in _AIRBORNE},
    **{
        (m, Request.MISSION): Mode.MISSION
        for m in (Mode.HOLD, Mode.TAKEOFF, Mode.RTL, Mode.OFFBOARD)
    },  # fmt: skip
    # PX4 takes OFFBOARD armed on the ground too (the setpoints then take off)
    **{(m, Request.OFFBOARD): Mode.OFFBOARD for m in (Mode.STANDBY, *_AIRBORNE)},
    **{(m, Request.RTL): Mode.RTL for m in _AIRBORNE},
    **{(m, Request.LAND): Mode.LAND for m in _AIRBORNE},
    (Mode.TAKEOFF, Request.DONE): Mode.HOLD,
    (Mode.MISSION, Request.DONE): Mode.HOLD,
    (Mode.REFERENCE, Request.DONE): Mode.HOLD,
    (Mode.RTL, Request.DONE): Mode.LAND,
    (Mode.LAND, Request.LANDED): Mode.STANDBY,
}

#: mode -> its PX4 mode (``mavcontract.modes``); a named reference flies as MISSION
PX4_MODES: Mapping[Mode, PX4Mode] = {
    Mode.STANDBY: PX4_NAMES["LOITER"],  # on the ground: HOLD, which QGC and MAVProxy name
    Mode.TAKEOFF: PX4_NAMES["TAKEOFF"],
    Mode.HOLD: PX4_NAMES["LOITER"],
    Mode.MISSION: PX4_NAMES["MISSION"],
    Mode.RTL: PX4_NAMES["RTL"],
    Mode.LAND: PX4_NAMES["LAND"],
    Mode.REFERENCE: PX4_NAMES["MISSION"],
    Mode.OFFBOARD: PX4_NAMES["OFFBOARD"],
}
#: the request a ground station makes by asking for a PX4 mode
REQUEST_OF_PX4: Mapping[PX4Mode, Request] = {
    PX4_NAMES["TAKEOFF"]: Request.TAKEOFF, PX4_NAMES["LOITER"]: Request.HOLD,
    PX4_NAMES["MISSION"]: Request.MISSION, PX4_NAMES["RTL"]: Request.RTL,
    PX4_NAMES["LAND"]: Request.LAND, PX4_NAMES["OFFBOARD"]: Request.OFFBOARD,
}  # fmt: skip

#: the mode a ground-station request asks for (asking for the mode flown already changes nothing)
MODE_OF_REQUEST: Mapping[Request, Mode] = {Request.TAKEOFF: Mode.TAKEOFF, Request.HOLD: Mode.HOLD,
                                          Request.MISSION: Mode.MISSION, Request.RTL: Mode.RTL,
                                          Request.LAND: Mode.LAND,
                                          Request.OFFBOARD: Mode.OFFBOARD}  # fmt: skip


def next_mode(current: Mode, request: Request) -> Mode | None:
    """The mode after ``request`` in ``current``, or None if the table has no such move."""
    return TRANSITIONS.get((current, request))
