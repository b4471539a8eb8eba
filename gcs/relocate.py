"""Move a mission planned at one place to another home (``gcs fly FILE --home``).

The rule: the mission keeps its shape about its planned home. Its reference
point is the file's planned home (a .plan's ``plannedHomePosition``, a WPL's
line 0), else its first position item (a file with no home, planned where it
takes off). Every item with a position keeps its local north/east offset
from that point (WGS-84 local tangent plane, :mod:`pymap3d`) about the new
home. Altitudes relative to home (frames 3, 6, 10, 11) are kept; AMSL ones
(frames 0, 5) move by the difference of the two homes' altitudes. Items
without a position (frame 2, DO_CHANGE_SPEED) and positions left unset
(latitude and longitude both 0: "where the vehicle is", as for NAV_LAND)
are kept as they are.
"""

from __future__ import annotations

import dataclasses

import pymap3d

from gcs.missionfile import DO_CHANGE_SPEED, FRAME_MISSION, FileItem, MissionFile

__all__ = ["AMSL_FRAMES", "reference_point", "relocate"]

#: MAV_FRAME_GLOBAL and MAV_FRAME_GLOBAL_INT: altitude above mean sea level
AMSL_FRAMES = (0, 5)


def _has_position(item: FileItem) -> bool:
    unset = item.lat == 0.0 and item.lon == 0.0
    return item.frame != FRAME_MISSION and item.command != DO_CHANGE_SPEED and not unset


def reference_point(mission: MissionFile) -> tuple[float, float, float] | None:
    """The point the mission is planned about: its planned home, else its first
    position item (lat, lon in degrees, alt in metres; None: no position at all)."""
    if mission.home is not None:
        return mission.home
    first = next((it for it in mission.items if _has_position(it)), None)
    return None if first is None else (first.lat, first.lon, first.alt)


def relocate(mission: MissionFile, home: tuple[float, float, float]) -> MissionFile:
    """``mission`` moved to ``home`` (LAT, LON deg, ALT m AMSL), with ``home`` as its
    planned home; a note says from where."""
    ref = reference_point(mission)
    if ref is None:
        return dataclasses.replace(mission, home=home)
    lat0, lon0, alt0 = ref
    # a reference from a first item with a relative altitude has no AMSL height: use home's
    ref_alt = alt0 if mission.home is not None else home[2]
    items = []
    for it in mission.items:
        if not _has_position(it):
            items.append(it)
            continue
        n, e, d = pymap3d.geodetic2ned(it.lat, it.lon, ref_alt, lat0, lon0, ref_alt)
        lat, lon, _ = pymap3d.ned2geodetic(n, e, d, home[0], home[1], home[2])
        alt = it.alt + (home[2] - ref_alt) if it.frame in AMSL_FRAMES else it.alt
        items.append(dataclasses.replace(it, lat=float(lat), lon=float(lon), alt=float(alt)))
    note = (f"moved from its planned home {lat0:.7f},{lon0:.7f} to {home[0]:.7f},{home[1]:.7f}"
            f" (--home)")  # fmt: skip
    return MissionFile(items, home, [*mission.notes, note])
