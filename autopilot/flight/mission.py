"""Mission items, their validation, and the vehicle side of the MAVLink mission protocol.

Supported items (any other command: MAV_MISSION_UNSUPPORTED; the old mission stays):

=====================  =====  =========================================
command                id     frame
=====================  =====  =========================================
NAV_WAYPOINT           16     global: 3/6 relative, 0/5 AMSL (p1 hold s, p2 acceptance m)
NAV_LOITER_TIME        19     global (p1 seconds)
NAV_RETURN_TO_LAUNCH   20     any
NAV_LAND               21     global
NAV_TAKEOFF            22     global
NAV_DELAY              93     any (p1 seconds, 0..3600; -1, a time of day, is refused)
DO_JUMP                177    any (p1 target seq, p2 repeat count; see flight.sequence)
DO_CHANGE_SPEED        178    any (p2 m/s)
DO_SET_ACTUATOR        187    any (p1-p4 outputs -1..1 or NaN; x, y 0; z index 0)
COMPONENT_ARM_DISARM   400    any (p1 1 arm, 0 disarm)
=====================  =====  =========================================

AMSL frames (MAV_FRAME_GLOBAL 0, GLOBAL_INT 5) carry the altitude above mean
sea level: every check and the flight convert it with the home's AMSL
altitude (``home_alt_m``); the item is stored and sent back as it came.
The same server (``mission_type``, ``validator``) carries the fence and
rally lists (:mod:`autopilot.flight.fence`), each in its own file.

Upload (GCS -> vehicle): MISSION_COUNT; the vehicle asks MISSION_REQUEST_INT
for each seq (re-asking after ``REQUEST_RETRY_S``, ``MAX_RETRIES`` times),
then answers MISSION_ACK. The new list replaces the old one only when it is
complete and valid: a failed, cancelled or timed-out upload leaves the old
mission exactly as it was. A second uploader during an upload gets DENIED.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT per request.
:class:`MissionServer` returns the messages to send; its only I/O is the
optional mission file (JSON in the state directory, written whole or not at
all by ``autopilot.statefile``; a file that is not JSON, nested too deep, has
a field of the wrong type or out of its MAVLink range (:func:`mission_from_json`),
or fails :func:`validate`, is set aside as ``mission.json.corrupt`` with one
line in ``notes``, and the vehicle starts with no mission).

Checks before a mission is accepted (:func:`validate`, first failure wins):

=======================================================  ==================
check                                                    MISSION_ACK
=======================================================  ==================
at most ``MAX_ITEMS`` items                              NO_SPACE
supported command                                        UNSUPPORTED
position items in a relative-altitude global frame       UNSUPPORTED_FRAME
latitude / longitude in range                            INVALID_PARAM5_X/6_Y
altitude finite, in range, not below home (not LAND)     INVALID_PARAM7
hold / loiter time finite, 0..3600 s                     INVALID_PARAM1
acceptance radius finite, 0..1000 m                      INVALID_PARAM2
speed finite, (0, 30] m/s                                INVALID
takeoff only as the first position item                  INVALID
inside the geofence: <= GF_MAX_HOR_DIST from home        INVALID_PARAM5_X
inside the geofence: altitude <= GF_MAX_VER_DIST         INVALID_PARAM7
within the hard limits, whatever the parameters say:     INVALID_PARAM5_X /
<= ``HARD_MAX_HOR_M`` from home, <= ``HARD_MAX_ALT_M`` up INVALID_PARAM7
home to first item <= MIS_DIST_1WP, legs <= MIS_DIST_WPS INVALID_PARAM5_X
=======================================================  ==================

The geofence and the hard limits hold whatever MIS_DIST_1WP / MIS_DIST_WPS say
(0 turns those off, not the fence): as PX4 refuses a mission it cannot fly, a
waypoint the vehicle could never reach inside its fence is refused at upload.
The hard limits are the largest fence the parameters allow (their maxima), so
with the fence off (0) a waypoint across the world is still refused.
Distances are great-circle (haversine) distances on the mean Earth radius.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pymap3d
from pymap3d.haversine import anglesep

from autopilot.flight.planned_home import without_planned_home
from autopilot.flight.sequence import DO_JUMP, Jump, OrderError, flight_order, resolve
from autopilot.statefile import read_json, reject, write_json
from mavcontract.presets import Home, SafetyParams, spec_of

__all__ = ["MissionItem", "MissionServer", "mission_from_json", "mission_to_json", "validate"]

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
NAV_DELAY, DO_CHANGE_SPEED, DO_SET_ACTUATOR, COMPONENT_ARM_DISARM = 93, 178, 187, 400
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
SUPPORTED = NAV_COMMANDS | {NAV_RTL, DO_CHANGE_SPEED, NAV_DELAY, DO_JUMP, DO_SET_ACTUATOR,
                            COMPONENT_ARM_DISARM}  # fmt: skip
RELATIVE_FRAMES = {3, 6}  # MAV_FRAME_GLOBAL_RELATIVE_ALT, ..._INT
AMSL_FRAMES = {0, 5}  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
GLOBAL_FRAMES = RELATIVE_FRAMES | AMSL_FRAMES
MAX_ITEMS = 2000
#: the farthest from home [m] and the highest above it [m] any item may be: the largest
#: geofence the parameters allow (GF_MAX_HOR_DIST, GF_MAX_VER_DIST maxima)
HARD_MAX_HOR_M = float(spec_of(SafetyParams, "fence_hor_m")["max"])
HARD_MAX_ALT_M = float(spec_of(SafetyParams, "fence_ver_m")["max"])
_WGS84 = pymap3d.Ellipsoid.from_name("wgs84")
_EARTH_RADIUS_M = (2.0 * _WGS84.semimajor_axis + _WGS84.semiminor_axis) / 3.0  # mean radius
REQUEST_RETRY_S = 0.25
MAX_RETRIES = 5

# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4 = 6, 7, 8, 9
INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 10, 11, 12
INVALID_SEQUENCE, DENIED, OPERATION_CANCELLED = 13, 14, 15


@dataclass(frozen=True)
class MissionItem:
    """One item as MISSION_ITEM_INT carries it (x/y degE7 in global frames)."""

    seq: int
    frame: int
    command: int
    current: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float

    @staticmethod
    def from_msg(m: Any) -> MissionItem:
        """From MISSION_ITEM_INT, or MISSION_ITEM (float degrees, converted)."""
        if m.get_type() == "MISSION_ITEM":
            x = _degE7(m.x)
            y = _degE7(m.y)
        else:
            x, y = int(m.x), int(m.y)
        return MissionItem(int(m.seq), int(m.frame), int(m.command), int(m.current),
                           int(m.autocontinue), (m.param1, m.param2, m.param3, m.param4),
                           x, y, float(m.z))  # fmt: skip


def position_problem(it: MissionItem) -> tuple[int, str] | None:
    """What is wrong with a position item's frame, latitude or longitude, as
    (MAV_MISSION_RESULT, reason); None if nothing (mission, fence and rally items)."""
    where = f"item {it.seq}"
    if it.frame not in GLOBAL_FRAMES:
        return UNSUPPORTED_FRAME, f"{where}: frame {it.frame} (use 0, 3, 5 or 6)"
    if not -900_000_000 <= it.x <= 900_000_000:
        return INVALID_PARAM5_X, f"{where}: latitude out of range"
    if not -1_800_000_000 <= it.y <= 1_800_000_000:
        return INVALID_PARAM6_Y, f"{where}: longitude out of range"
    return None


def relative_alt(it: MissionItem, home_alt_m: float) -> float:
    """The item's altitude above home [m] (AMSL frames converted with home's AMSL altitude)."""
    return it.z - home_alt_m if it.frame in AMSL_FRAMES else it.z


def jumps_of(items: list[MissionItem]) -> list[Jump | None]:
    """The DO_JUMP of every item (None for any other), for :mod:`autopilot.flight.sequence`."""
    return [Jump(int(it.params[0]), int(it.params[1])) if it.command == DO_JUMP else None
            for it in items]  # fmt: skip


def _degE7(value: float) -> int:
    if not math.isfinite(value) or abs(value) > 1e3:
        return 2**31 - 1  # out of range on purpose: validation reports it
    return int(round(value * 1e7))


@dataclass(frozen=True)
class Limits:
    """Mission limits [m] (0: off): home to the first position item (MIS_DIST_1WP),
    between items (MIS_DIST_WPS), the geofence from home (GF_MAX_HOR_DIST) and up
    (GF_MAX_VER_DIST)."""

    first_m: float = 0.0
    leg_m: float = 0.0
    fence_hor_m: float = 0.0
    fence_ver_m: float = 0.0

    @staticmethod
    def from_params(get: Callable[[str], float]) -> Limits:
        """From the parameters ``get(name)`` returns."""
        return Limits(get("MIS_DIST_1WP"), get("MIS_DIST_WPS"), get("GF_MAX_HOR_DIST"),
                      get("GF_MAX_VER_DIST"))  # fmt: skip


def _horizontal_m(a: tuple[int, int], b: tuple[int, int]) -> float:
    """Great-circle distance [m] between two (lat, lon) degE7 points."""
    sep = anglesep(a[1] * 1e-7, a[0] * 1e-7, b[1] * 1e-7, b[0] * 1e-7)
    return math.radians(float(sep)) * _EARTH_RADIUS_M


def _fence(
    items: list[MissionItem], home: tuple[int, int] | None, lim: Limits, home_alt_m: float
) -> tuple[int, str]:
    """Every position item inside the geofence (where it is on) and the hard limits."""
    hor = lim.fence_hor_m if 0.0 < lim.fence_hor_m <= HARD_MAX_HOR_M else HARD_MAX_HOR_M
    ver = lim.fence_ver_m if 0.0 < lim.fence_ver_m <= HARD_MAX_ALT_M else HARD_MAX_ALT_M
    # each reason fits one 50-character STATUSTEXT
    hor_name = "GF_MAX_HOR_DIST" if hor == lim.fence_hor_m else "hard limit"
    ver_name = "GF_MAX_VER_DIST" if ver == lim.fence_ver_m else "hard limit"
    for it in items:
        if it.command not in NAV_COMMANDS:
            continue
        up = relative_alt(it, home_alt_m)
        if up > ver:
            return INVALID_PARAM7, f"item {it.seq}: {up:.0f} m up > {ver_name} {ver:g} m"
        if home is not None:
            d = _horizontal_m(home, (it.x, it.y))
            if d > hor:
                return INVALID_PARAM5_X, f"item {it.seq}: {d:.0f} m out > {hor_name} {hor:g} m"
    return ACCEPTED, "ok"


def _distances(items: list[MissionItem], home: tuple[int, int], lim: Limits) -> tuple[int, str]:
    last: tuple[int, int] | None = None
    for it in items:
        if it.command not in NAV_COMMANDS:
            continue
        here = (it.x, it.y)
        limit, start, what = (lim.first_m, home, "home") if last is None else (
            lim.leg_m, last, "previous item")  # fmt: skip
        d = _horizontal_m(start, here)
        if limit > 0 and d > limit:
            name = "MIS_DIST_1WP" if last is None else "MIS_DIST_WPS"
            return INVALID_PARAM5_X, f"item {it.seq}: {d:.0f} m from {what} > {name} {limit:g}"
        last = here
    return ACCEPTED, "ok"


def validate(
    items: list[MissionItem],
    home: tuple[int, int] | None = None,
    limits: Limits = Limits(),
    home_alt_m: float = Home().alt_m,
) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for a complete list; ACCEPTED if it can be flown.

    ``limits`` add the geofence (its altitude always, its distance with ``home``,
    lat, lon degE7) and, with ``home``, the MIS_DIST checks; the hard limits always hold.
    ``home_alt_m`` [m AMSL] converts the altitude of items in an AMSL frame.
    """
    if len(items) > MAX_ITEMS:
        return NO_SPACE, f"{len(items)} items, at most {MAX_ITEMS}"
    seen_position = False
    for it in items:
        where = f"item {it.seq}"
        if it.command not in SUPPORTED:
            return UNSUPPORTED, f"{where}: command {it.command} is not supported"
        if it.command in NAV_COMMANDS:
            bad = position_problem(it)
            if bad is not None:
                return bad
            up = relative_alt(it, home_alt_m)
            if not math.isfinite(up) or not -1000.0 <= up <= 10000.0:
                return INVALID_PARAM7, f"{where}: altitude {it.z} out of range"
            if up < 0.0 and it.command != NAV_LAND:
                return INVALID_PARAM7, f"{where}: altitude {up:g} m is below home"
            if it.command == NAV_TAKEOFF and seen_position:
                return INVALID, f"{where}: takeoff must be the first position item"
            seen_position = True
        p1, p2 = it.params[0], it.params[1]
        if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not (
            math.isfinite(p1) and 0.0 <= p1 <= 3600.0
        ):
            return INVALID_PARAM1, f"{where}: hold/loiter time {p1} out of range"
        if it.command == NAV_WAYPOINT and not (math.isfinite(p2) and 0.0 <= p2 <= 1000.0):
            return INVALID_PARAM2, f"{where}: acceptance radius {p2} out of range"
        if it.command == DO_CHANGE_SPEED and not (
            math.isfinite(it.params[1]) and 0.0 < it.params[1] <= 30.0
        ):
            return INVALID, f"{where}: speed {it.params[1]} m/s out of range (0, 30]"
        bad = _check_command_item(it, len(items))
        if bad is not None:
            return bad
    try:
        flight_order(jumps_of(items))
    except OrderError as exc:
        return INVALID, str(exc)
    code, reason = _fence(items, home, limits, home_alt_m)
    if code == ACCEPTED and home is not None:
        return _distances(items, home, limits)
    return code, reason


def _check_command_item(it: MissionItem, n: int) -> tuple[int, str] | None:
    """The checks of NAV_DELAY, DO_JUMP, DO_SET_ACTUATOR, COMPONENT_ARM_DISARM."""
    where, (p1, p2, _p3, _p4) = f"item {it.seq}", it.params
    if it.command == NAV_DELAY and not (math.isfinite(p1) and 0.0 <= p1 <= 3600.0):
        return INVALID_PARAM1, f"{where}: delay {p1} s (0..3600; no time of day)"
    if it.command == DO_JUMP:
        if not (math.isfinite(p1) and p1 == int(p1) and 0 <= p1 < n and p1 != it.seq):
            return INVALID_PARAM1, f"{where}: jump target {p1} is not another item"
        if not (math.isfinite(p2) and p2 == int(p2) and 0 <= p2 <= 65535):
            return INVALID_PARAM2, f"{where}: repeat count {p2} (0..65535)"
    if it.command == DO_SET_ACTUATOR:
        codes = (INVALID_PARAM1, INVALID_PARAM2, INVALID_PARAM3, INVALID_PARAM4)
        for k, (code, v) in enumerate(zip(codes, it.params, strict=True)):
            if not (math.isnan(v) or -1.0 <= v <= 1.0):
                return code, f"{where}: actuator {k + 1} value {v} (-1..1 or NaN)"
        if it.x != 0 or it.y != 0:
            return INVALID_PARAM5_X, f"{where}: actuators 5-6 only by command"
        if it.z != 0.0:
            return INVALID_PARAM7, f"{where}: actuator set {it.z:g} (only 0)"
    if it.command == COMPONENT_ARM_DISARM and p1 not in (0.0, 1.0):
        return INVALID_PARAM1, f"{where}: arm {p1} (1 arm, 0 disarm)"
    return None


#: the fields of a stored item with the MAVLink range of each (MISSION_ITEM_INT's types)
INT_FIELDS = {"seq": (0, 65535), "frame": (0, 255), "command": (0, 65535),
              "current": (0, 255), "autocontinue": (0, 255),
              "x": (-(2**31), 2**31 - 1), "y": (-(2**31), 2**31 - 1)}  # fmt: skip
ITEM_KEYS = {*INT_FIELDS, "params", "z"}


def mission_to_json(items: list[MissionItem], current: int) -> dict[str, Any]:
    """The mission as stored: ``{"current": seq, "items": [...]}``; a parameter that is
    not finite (NaN: "unchanged", as PX4 reads a yaw; no item has a use for an infinity)
    is stored as null, read back as NaN (z too: MAVSDK's RTL item carries a NaN z)."""
    rows = [{"seq": it.seq, "frame": it.frame, "command": it.command, "current": it.current,
             "autocontinue": it.autocontinue,
             "params": [p if math.isfinite(p) else None for p in it.params],
             "x": it.x, "y": it.y,
             "z": it.z if math.isfinite(it.z) else None} for it in items]  # fmt: skip
    return {"current": current, "items": rows}


def _number(value: Any, what: str) -> float:
    if type(value) not in (int, float) or not math.isfinite(value) or abs(value) > 3.5e38:
        raise ValueError(f"{what} is not a finite float32 number")
    return float(value)


def mission_from_json(value: Any) -> tuple[list[MissionItem], int]:
    """Items and current seq of a stored mission (as :func:`mission_to_json` writes);
    ValueError naming the first field of the wrong type or out of its range."""
    if not isinstance(value, dict) or set(value) != {"current", "items"}:
        raise ValueError('not an object with exactly "current" and "items"')
    rows = value["items"]
    if not isinstance(rows, list) or len(rows) > MAX_ITEMS:
        raise ValueError(f'"items" is not a list of at most {MAX_ITEMS}')
    items = []
    for i, row in enumerate(rows):
        where = f"item {i}"
        if not isinstance(row, dict) or set(row) != ITEM_KEYS:
            raise ValueError(f"{where} is not an object with {', '.join(sorted(ITEM_KEYS))}")
        for name, (low, high) in INT_FIELDS.items():
            v = row[name]
            if type(v) is not int or not low <= v <= high:
                raise ValueError(f"{where}: {name} is not an integer {low}..{high}")
        params = row["params"]
        if not isinstance(params, list) or len(params) != 4:
            raise ValueError(f"{where}: params is not a list of 4")
        p = tuple(math.nan if v is None else _number(v, f"{where}: a param") for v in params)
        if row["seq"] != i:
            raise ValueError(f"{where}: seq {row['seq']} (items out of sequence)")
        items.append(MissionItem(i, row["frame"], row["command"], row["current"],
                                 row["autocontinue"], p, row["x"], row["y"],  # type: ignore[arg-type]
                                 math.nan if row["z"] is None
                                 else _number(row["z"], f"{where}: z")))  # fmt: skip
    current = value["current"]
    if type(current) is not int or not 0 <= current < max(1, len(items)):
        raise ValueError(f'"current" is not an item seq 0..{max(0, len(items) - 1)}')
    return items, current


@dataclass
class _Upload:
    peer: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_request: float = 0.0
    retries: int = 0
    reply_to: Any = None  # the runner's token for the uploader (set by the link)


class MissionServer:
    """The vehicle side of the mission protocol for one mission type.

    Parameters
    ----------
    home : (int, int), optional
        Home (lat, lon) [degE7] for the distance checks.
    limits : callable, optional
        The current :class:`Limits` (read at each validation: parameters change).
    path : Path, optional
        Mission file: loaded at start, rewritten on every accepted change.
    home_alt_m : float
        Home's altitude [m AMSL] (items in an AMSL frame).
    mission_type : int
        MAV_MISSION_TYPE served (0 mission, 1 fence, 2 rally); every message it
        sends carries it, a message for another type is refused.
    validator : callable, optional
        The check of a complete list of this type (default :func:`validate`).
    """

    def __init__(
        self, home: tuple[int, int] | None = None, limits: Callable[[], Limits] = Limits,
        path: Path | None = None, home_alt_m: float = Home().alt_m, mission_type: int = 0,
        validator: Callable[[list[MissionItem]], tuple[int, str]] | None = None,
    ) -> None:  # fmt: skip
        self.home_alt_m, self.mission_type, self.validator = home_alt_m, mission_type, validator
        self.items: list[MissionItem] = []
        self.current = 0
        self.upload: _Upload | None = None
        self.version = 0  # bumps when a new mission replaces the old one
        self.version_current = 0  # bumps when a ground station sets the current item
        self.last_result = ""
        self.home, self.limits, self.path = home, limits, path
        self.notes: list[str] = []  # what loading the file found (for STATUSTEXT and the log)
        if path is not None:
            self._load(path)

    def check(self, items: list[MissionItem] | None = None) -> tuple[int, str]:
        """:func:`validate` with this server's home and current limits (default: the mission)."""
        items = self.items if items is None else items
        if self.validator is not None:
            return self.validator(items)
        return validate(items, self.home, self.limits(), self.home_alt_m)

    def _replace(self, items: list[MissionItem], current: int) -> None:
        self.items, self.current = items, current
        self.version += 1
        self.save()

    # -- persistence -------------------------------------------------------------
    def save(self) -> None:
        if self.path is not None:
            write_json(self.path, mission_to_json(self.items, self.current))

    def _load(self, path: Path) -> None:
        value, note = read_json(path)
        if value is None:
            if note is not None:
                self.notes.append(f"{self._what} file {note}")
            return
        try:
            items, current = mission_from_json(value)
        except ValueError as exc:
            self.notes.append(f"{self._what} file {reject(path, str(exc))}")
            return
        code, reason = self.check(items)
        if code != ACCEPTED:
            self.notes.append(f"{self._what} file {reject(path, reason)}")
            return
        self.items, self.current = items, current
        self.version += 1
        self.notes.append(f"{self._what} of {len(items)} items restored")

    @property
    def _what(self) -> str:
        return ("mission", "fence", "rally")[self.mission_type]

    # each handler returns a list of (message name, kwargs) to send to the peer
    def on_count(self, m: Any, peer: tuple[int, int], now: float) -> list[tuple[str, dict]]:
        mt = self.mission_type
        if getattr(m, "mission_type", 0) != mt:
            return [_ack(peer, UNSUPPORTED, m.mission_type)]
        if self.upload is not None and self.upload.peer != peer:
            return [_ack(peer, DENIED, mt)]
        if m.count == 0:
            self.upload = None
            self._replace([], 0)
            self.last_result = f"{self._what} cleared"
            return [_ack(peer, ACCEPTED, mt)]
        if m.count > MAX_ITEMS:
            return [_ack(peer, NO_SPACE, mt)]
        self.upload = _Upload(peer, int(m.count), last_request=now)
        return [_request(peer, 0, mt)]

    def on_item(self, m: Any, peer: tuple[int, int], now: float) -> list[tuple[str, dict]]:
        up = self.upload
        if up is None or up.peer != peer:
            return []
        mt = self.mission_type
        if m.seq != len(up.items):
            return [_request(peer, len(up.items), mt)] if m.seq > len(up.items) else []
        up.items.append(MissionItem.from_msg(m))
        up.retries, up.last_request = 0, now
        if len(up.items) < up.count:
            return [_request(peer, len(up.items), mt)]
        self.upload = None
        items = up.items
        if mt == 0:  # MAV_MISSION_TYPE_MISSION: a WPL file's line 0, as MAVProxy sends it
            items = without_planned_home(items)
        code, reason = self.check(items)
        if code == ACCEPTED:
            self._replace(list(items), next((i for i, it in enumerate(items) if it.current), 0))
        what = self._what
        self.last_result = reason if code else f"{what} of {len(items)} items accepted"
        if code == ACCEPTED and len(items) < len(up.items):
            self.last_result += " (item 0, a planned home, not flown)"
        return [_ack(peer, code, mt)]

    def tick(self, now: float) -> list[tuple[str, dict]]:
        """Re-request a missing item, or give up after ``MAX_RETRIES``."""
        up = self.upload
        if up is None or now - up.last_request < REQUEST_RETRY_S:
            return []
        if up.retries >= MAX_RETRIES:
            self.upload = None
            self.last_result = f"{self._what} upload timed out: old list kept"
            return [_ack(up.peer, OPERATION_CANCELLED, self.mission_type)]
        up.retries += 1
        up.last_request = now
        return [_request(up.peer, len(up.items), self.mission_type)]

    def on_request_list(self, m: Any, peer: tuple[int, int]) -> list[tuple[str, dict]]:
        if getattr(m, "mission_type", 0) != self.mission_type:
            return [("mission_count", dict(target_system=peer[0], target_component=peer[1],
                                           count=0, mission_type=m.mission_type))]  # fmt: skip
        return [("mission_count", dict(target_system=peer[0], target_component=peer[1],
                                       count=len(self.items),
                                       mission_type=self.mission_type))]  # fmt: skip

    def on_request(self, m: Any, peer: tuple[int, int], as_int: bool) -> list[tuple[str, dict]]:
        if not 0 <= m.seq < len(self.items):
            return [_ack(peer, INVALID_SEQUENCE, self.mission_type)]
        it = self.items[m.seq]
        common = dict(target_system=peer[0], target_component=peer[1], seq=it.seq,
                      frame=it.frame, command=it.command,
                      current=1 if it.seq == self.current else 0, autocontinue=it.autocontinue,
                      param1=it.params[0], param2=it.params[1], param3=it.params[2],
                      param4=it.params[3], z=it.z,
                      mission_type=self.mission_type)  # fmt: skip
        if as_int:
            return [("mission_item_int", dict(common, x=it.x, y=it.y))]
        return [("mission_item", dict(common, x=it.x * 1e-7, y=it.y * 1e-7))]

    def on_clear(self, m: Any, peer: tuple[int, int]) -> list[tuple[str, dict]]:
        self._replace([], 0)
        return [_ack(peer, ACCEPTED, self.mission_type)]

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT: a DO_JUMP is followed to its target (not counted), as
        PX4 resolves a current item that is a jump; False if no such item."""
        if not 0 <= seq < len(self.items):
            return False
        target = resolve(jumps_of(self.items), seq)
        if not 0 <= target < len(self.items):
            return False
        self.current = target
        self.version_current += 1
        return True


def _ack(peer: tuple[int, int], code: int, mission_type: int = 0) -> tuple[str, dict]:
    return ("mission_ack", dict(target_system=peer[0], target_component=peer[1], type=code,
                                mission_type=mission_type))  # fmt: skip


def _request(peer: tuple[int, int], seq: int, mission_type: int = 0) -> tuple[str, dict]:
    return ("mission_request_int", dict(target_system=peer[0], target_component=peer[1],
                                        seq=seq, mission_type=mission_type))  # fmt: skip
