"""Geofence areas and rally points: what MAV_MISSION_TYPE_FENCE and _RALLY carry.

Items as QGroundControl and MAVSDK's geofence plugin upload them (PX4 stores
them apart from the mission, and so do we: ``fence.json``, ``rally.json``):

==========================================  =====  ======================================
command                                     id     fields
==========================================  =====  ======================================
NAV_FENCE_POLYGON_VERTEX_INCLUSION          5001   one item per vertex, p1 vertex count
NAV_FENCE_POLYGON_VERTEX_EXCLUSION          5002   (>= 3, the same on every vertex)
NAV_FENCE_CIRCLE_INCLUSION                  5003   centre x/y, p1 radius [m] (> 0)
NAV_FENCE_CIRCLE_EXCLUSION                  5004
NAV_RALLY_POINT (rally list only)           5100   x/y, z altitude (frame 3/6 relative,
                                                   0/5 AMSL)
==========================================  =====  ======================================

Frames: the global ones (0, 3, 5, 6); a fence's altitude is not used (PX4's
polygons and circles are horizontal; the altitude limit is GF_MAX_VER_DIST).

Enforcement (PX4's rule, ``Geofence::isInsidePolygonOrCircle``): the vehicle
must be inside at least one inclusion area, if there is any, and inside no
exclusion area. :meth:`FenceAreas.violation_m` says by how much it is not
[m]: positive outside (a breach), negative inside, so the failsafe clears
only once the vehicle is back in by a margin. Areas are in local NED about
home, converted once per upload (pymap3d, as every position here).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from autopilot.flight.mission import (
    ACCEPTED,
    INVALID,
    INVALID_PARAM1,
    INVALID_PARAM7,
    NO_SPACE,
    UNSUPPORTED,
    MissionItem,
    position_problem,
)
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.presets import Home

__all__ = [
    "FENCE_TYPE",
    "RALLY_TYPE",
    "FenceAreas",
    "rally_points",
    "validate_fence",
    "validate_rally",
]

FENCE_TYPE, RALLY_TYPE = 1, 2  # MAV_MISSION_TYPE
POLY_IN, POLY_OUT, CIRCLE_IN, CIRCLE_OUT = 5001, 5002, 5003, 5004
RALLY_POINT = 5100
GLOBAL_FRAMES = {0, 3, 5, 6}
AMSL_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
MAX_FENCE_ITEMS = 256
MAX_RALLY_ITEMS = 32
MAX_RADIUS_M = 100_000.0


def validate_fence(items: list[MissionItem]) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for a complete fence list; ACCEPTED if usable."""
    if len(items) > MAX_FENCE_ITEMS:
        return NO_SPACE, f"{len(items)} fence items, at most {MAX_FENCE_ITEMS}"
    i = 0
    while i < len(items):
        it = items[i]
        bad = position_problem(it)
        if bad is not None:
            return bad
        p1 = it.params[0]
        if it.command in (CIRCLE_IN, CIRCLE_OUT):
            if not (math.isfinite(p1) and 0.0 < p1 <= MAX_RADIUS_M):
                return INVALID_PARAM1, f"item {it.seq}: radius {p1} out of range"
            i += 1
            continue
        if it.command not in (POLY_IN, POLY_OUT):
            return UNSUPPORTED, f"item {it.seq}: command {it.command} is not a fence item"
        if not (math.isfinite(p1) and p1 == int(p1) and p1 >= 3):
            return INVALID_PARAM1, f"item {it.seq}: vertex count {p1} (at least 3)"
        count = int(p1)
        group = items[i : i + count]
        if len(group) < count or any(g.command != it.command or g.params[0] != p1 for g in group):
            return INVALID, f"item {it.seq}: polygon of {count} vertices is incomplete"
        for g in group[1:]:
            bad = position_problem(g)
            if bad is not None:
                return bad
        i += count
    return ACCEPTED, "ok"


def validate_rally(items: list[MissionItem]) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for a complete rally list; ACCEPTED if usable."""
    if len(items) > MAX_RALLY_ITEMS:
        return NO_SPACE, f"{len(items)} rally points, at most {MAX_RALLY_ITEMS}"
    for it in items:
        if it.command != RALLY_POINT:
            return UNSUPPORTED, f"item {it.seq}: command {it.command} is not a rally point"
        bad = position_problem(it)
        if bad is not None:
            return bad
        if not (math.isfinite(it.z) and -1000.0 <= it.z <= 10000.0):
            return INVALID_PARAM7, f"item {it.seq}: altitude {it.z} out of range"
    return ACCEPTED, "ok"


def _ned(it: MissionItem, home: Home, alt_m: float = 0.0) -> np.ndarray:
    """The item's point in local NED [m] (altitude ``alt_m`` AMSL)."""
    return geodetic_to_ned(it.x * 1e-7, it.y * 1e-7, alt_m, home)


def rally_points(items: list[MissionItem], home: Home) -> list[np.ndarray]:
    """Rally points in local NED [m] (their altitude: AMSL frames as given, else relative)."""
    out = []
    for it in items:
        alt = it.z if it.frame in AMSL_FRAMES else home.alt_m + it.z
        out.append(_ned(it, home, alt))
    return out


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    t = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + t * ab)))


def _inside(p: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd rule in the north-east plane."""
    inside = False
    n = len(poly)
    for k in range(n):
        (y1, x1), (y2, x2) = poly[k], poly[(k + 1) % n]  # (north, east)
        if (y1 > p[0]) != (y2 > p[0]):
            x_cross = x1 + (p[0] - y1) * (x2 - x1) / (y2 - y1)
            if p[1] < x_cross:
                inside = not inside
    return inside


@dataclass(frozen=True)
class _Area:
    inclusion: bool
    vertices: np.ndarray | None  # (n, 2) north, east [m]; None for a circle
    centre: np.ndarray  # (2,) [m]
    radius_m: float

    def outside_m(self, p: np.ndarray) -> float:
        """Distance [m] of ``p`` (north, east) outside the area (negative inside)."""
        if self.vertices is None:
            return float(np.linalg.norm(p - self.centre)) - self.radius_m
        v = self.vertices
        edge = min(_segment_distance(p, v[k], v[(k + 1) % len(v)]) for k in range(len(v)))
        return -edge if _inside(p, v) else edge


class FenceAreas:
    """The uploaded fence, in local NED about ``home``; empty: no area constraint."""

    def __init__(self, items: list[MissionItem], home: Home) -> None:
        self.areas: list[_Area] = []
        i = 0
        while i < len(items):
            it = items[i]
            if it.command in (CIRCLE_IN, CIRCLE_OUT):
                c = _ned(it, home, home.alt_m)[:2]
                self.areas.append(_Area(it.command == CIRCLE_IN, None, c, float(it.params[0])))
                i += 1
                continue
            count = int(it.params[0])
            verts = np.array([_ned(g, home, home.alt_m)[:2] for g in items[i : i + count]])
            self.areas.append(_Area(it.command == POLY_IN, verts, verts.mean(axis=0), 0.0))
            i += count

    def violation_m(self, x_ned: np.ndarray) -> float:
        """How far [m] the point is from obeying the fence: > 0 a breach (outside every
        inclusion area, or inside an exclusion one), < 0 inside by that much; -inf with
        no area."""
        p = np.asarray(x_ned, dtype=float)[:2]
        inc = [a.outside_m(p) for a in self.areas if a.inclusion]
        exc = [-a.outside_m(p) for a in self.areas if not a.inclusion]
        return max(min(inc, default=-math.inf), max(exc, default=-math.inf))
