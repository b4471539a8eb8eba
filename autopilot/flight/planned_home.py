"""A planned home uploaded as mission item 0 (MAVProxy ``wp load`` of a WPL 110 file).

A ``QGC WPL 110`` file holds the planned home at line 0 (QGroundControl and
Mission Planner read it so; ``gcs mission make`` writes it so). Ground
stations made for ArduPilot, where mission item 0 is home, upload the file
as it is: MAVProxy's ``wp load`` sends line 0 as item 0. PX4 numbers the
flyable items from 0, so such an upload would fly to home first; here item 0
is taken for the planned home, and not stored as a mission item, when it is
what that line holds: seq 0, NAV_WAYPOINT (16) in MAV_FRAME_GLOBAL(_INT)
(0 or 5, AMSL altitude), followed by a NAV_TAKEOFF. A multicopter on the
ground cannot fly to a waypoint before it takes off, so a mission that
starts with an AMSL waypoint and then takes off means that line; one whose
first AMSL waypoint comes after its takeoff (or with no takeoff after it) is
flown as written.
"""

from __future__ import annotations

import dataclasses
from typing import Any

__all__ = ["is_planned_home", "without_planned_home"]

NAV_WAYPOINT, NAV_TAKEOFF = 16, 22
GLOBAL_FRAMES = (0, 5)  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT


def is_planned_home(items: list[Any]) -> bool:
    """True if ``items`` (uploaded MissionItems, in order) begin with a planned home."""
    if len(items) < 2:
        return False
    first = items[0]
    return (first.seq == 0 and first.command == NAV_WAYPOINT and first.frame in GLOBAL_FRAMES
            and items[1].command == NAV_TAKEOFF)  # fmt: skip


def without_planned_home(items: list[Any]) -> list[Any]:
    """The flyable items: a leading planned home dropped, the rest renumbered from 0."""
    if not is_planned_home(items):
        return items
    return [dataclasses.replace(it, seq=i) for i, it in enumerate(items[1:])]
