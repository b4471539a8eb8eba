"""Flight modes as a table: which request takes which mode to which, and their PX4 codes.

A request is what a ground station asks (a command or a mode change) or what
the flight itself reports (``done``: the mode's reference is flown out;
``landed``). ``next_mode(current, request)`` is a pure lookup; a request
with no entry is refused (the caller answers DENIED and says why).
"""

from __future__ import annotations

import enum
from collections.abc import Mapping

__all__ = ["MODE_OF_REQUEST", "PX4_MODES", "TRANSITIONS", "Mode", "Request", "next_mode"]


class Mode(enum.Enum):
    STANDBY = "standby"  # on the ground (armed or not)
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"
    REFERENCE = "reference"  # a named reference flown on its own (tests, SITL demos)


class Request(enum.Enum):
    TAKEOFF = "takeoff"
    HOLD = "hold"
    MISSION = "mission"
    RTL = "rtl"
    LAND = "land"
    DONE = "done"  # the mode's reference is complete
    LANDED = "landed"


_AIRBORNE = (Mode.TAKEOFF, Mode.HOLD, Mode.MISSION, Mode.RTL, Mode.LAND, Mode.REFERENCE)

TRANSITIONS: Mapping[tuple[Mode, Request], Mode] = {
    (Mode.STANDBY, Request.TAKEOFF): Mode.TAKEOFF,
    (Mode.STANDBY, Request.MISSION): Mode.MISSION,  # a mission starts with its takeoff
    **{(m, Request.HOLD): Mode.HOLD for m in _AIRBORNE},
    **{(m, Request.MISSION): Mode.MISSION for m in (Mode.HOLD, Mode.TAKEOFF, Mode.RTL)},
    **{(m, Request.RTL): Mode.RTL for m in _AIRBORNE},
    **{(m, Request.LAND): Mode.LAND for m in _AIRBORNE},
    (Mode.TAKEOFF, Request.DONE): Mode.HOLD,
    (Mode.MISSION, Request.DONE): Mode.HOLD,
    (Mode.REFERENCE, Request.DONE): Mode.HOLD,
    (Mode.RTL, Request.DONE): Mode.LAND,
    (Mode.LAND, Request.LANDED): Mode.STANDBY,
}

#: mode -> (PX4 main mode, sub mode): AUTO (4) with READY 1, TAKEOFF 2, LOITER 3,
#: MISSION 4, RTL 5, LAND 6
PX4_MODES: Mapping[Mode, tuple[int, int]] = {
    Mode.STANDBY: (4, 1),
    Mode.TAKEOFF: (4, 2),
    Mode.HOLD: (4, 3),
    Mode.MISSION: (4, 4),
    Mode.RTL: (4, 5),
    Mode.LAND: (4, 6),
    Mode.REFERENCE: (4, 4),
}
REQUEST_OF_PX4 = {(4, 2): Request.TAKEOFF, (4, 3): Request.HOLD, (4, 4): Request.MISSION,
                  (4, 5): Request.RTL, (4, 6): Request.LAND}  # fmt: skip

#: the mode a ground-station request asks for (asking for the mode flown already changes nothing)
MODE_OF_REQUEST: Mapping[Request, Mode] = {Request.TAKEOFF: Mode.TAKEOFF, Request.HOLD: Mode.HOLD,
                                          Request.MISSION: Mode.MISSION, Request.RTL: Mode.RTL,
                                          Request.LAND: Mode.LAND}  # fmt: skip


def next_mode(current: Mode, request: Request) -> Mode | None:
    """The mode after ``request`` in ``current``, or None if the table has no such move."""
    return TRANSITIONS.get((current, request))
