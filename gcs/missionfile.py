"""Mission files: QGC WPL 110 and QGroundControl .plan, read, written and made.

- WPL: first line ``QGC WPL 110`` (``120``, ``100`` and ``PB 110`` are read
  too), then one item per line, 12 fields separated by tabs (or spaces):
  ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``; ``#``
  lines are comments. The planned home, as QGroundControl reads it
  (``MissionController::_loadTextMissionFile``): in a ``QGC WPL 110`` file
  the first item line is the planned home, whatever it holds, and only its
  latitude, longitude and altitude are used; a ``QGC WPL 120`` file has no
  home line. We write line 0 as Mission Planner does: ``0 1 0 16 0 0 0 0
  LAT LON ALT 1`` (seq 0, current 1, MAV_FRAME_GLOBAL, NAV_WAYPOINT, AMSL
  altitude), the flyable items from seq 1. We read QGC's rule with one
  exception, for our own older files, which began with the takeoff at line
  0: a line 0 whose command is not NAV_WAYPOINT (16, or 0 as old Mission
  Planner files have) is flown, and a note says QGC would take it as home. A
  home line at latitude and longitude 0 (Mission Planner's "no home yet") is
  no home. ``100`` and ``PB 110`` files: a first item with frame 0 and current
  1 is the home.
- .plan: QGC's JSON (``fileType: Plan``), SimpleItems only.
- ``make_mission(name)``: a trajectory of the paper as a mission: a takeoff
  to its start altitude at its start point, then waypoints every ``step_s``
  seconds of the reference, each preceded by a DO_CHANGE_SPEED with that
  leg's mean speed, and a landing at its end. The scenario's disturbances (the
  T3 gust) are not in the file: they belong to the vehicle (``--scenario``).

Every error names the file (and the line, where the file has lines that
matter: a WPL line, the JSON syntax error of a .plan; else the mission item)
and is a :class:`MissionFileError`: bytes that are not UTF-8, a JSON value of
the wrong type anywhere, numbers out of range or not finite. :func:`check_flyable`
also refuses a file with no position item (a header-only WPL), so ``gcs fly``
and ``gcs mission upload`` stop before starting or sending anything.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d

from mavcontract.presets import Home
from mavcontract.trajectory import make_trajectory

__all__ = [
    "FileItem",
    "MissionFile",
    "MissionFileError",
    "check_flyable",
    "make_mission",
    "read",
    "write",
]

NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178
FRAME_MISSION, FRAME_GLOBAL, FRAME_RELATIVE = 2, 0, 3
WPL_HEADERS = ("QGC WPL 110", "QGC WPL 120", "QGC WPL 100", "QGC WPL PB 110")
#: commands a WPL 110 line 0 has when it is the planned home (Mission Planner's 0 included)
HOME_LINE_COMMANDS = (0, NAV_WAYPOINT)


class MissionFileError(ValueError):
    """A mission file that cannot be used; the message names file and line."""


@dataclass(frozen=True)
class FileItem:
    """One mission item in float degrees (as files hold them)."""

    frame: int
    command: int
    params: tuple[float, float, float, float]
    lat: float
    lon: float
    alt: float
    autocontinue: int = 1


@dataclass
class MissionFile:
    items: list[FileItem]
    home: tuple[float, float, float] | None = None
    notes: list[str] = field(default_factory=list)


#: the commands that carry a position: a mission needs one to be flown
POSITION_COMMANDS = (NAV_WAYPOINT, 19, NAV_LAND, NAV_TAKEOFF)


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MissionFileError(f"{where}: {text!r} is not a number") from None


def _integer(value: object, what: str, where: str, top: int) -> int:
    """A whole number in [0, top] from WPL text or a JSON value."""
    if isinstance(value, str):
        value = _number(value, where)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: {what} {value!r} is not a number")
    if not (math.isfinite(value) and value == int(value) and 0 <= value <= top):
        raise MissionFileError(f"{where}: {what} {value!r} is not a whole number in 0..{top}")
    return int(value)


def _decode(path: Path, data: bytes) -> str:
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise MissionFileError(f"{path}:{line}: not UTF-8 text (byte {exc.start})") from None


_FLOAT32_MAX = 3.4028234663852886e38  # a MISSION_ITEM_INT parameter or z is a float32
_DEGE7_MAX = (2**31 - 1) / 1e7  # x, y are int32 degE7


def _check_coords(item: FileItem, where: str) -> None:
    for name, v in (*zip(("param1", "param2", "param3", "param4"), item.params, strict=True),
                    ("altitude", item.alt)):  # fmt: skip
        if math.isfinite(v) and abs(v) > _FLOAT32_MAX:
            raise MissionFileError(f"{where}: {name} {v:g} does not fit a MAVLink float")
    for name, v in (("x (latitude)", item.lat), ("y (longitude)", item.lon)):
        if not math.isnan(v) and not abs(v) <= _DEGE7_MAX:
            raise MissionFileError(f"{where}: {name} {v:g} does not fit MISSION_ITEM_INT")
    if item.frame == FRAME_MISSION or item.command == DO_CHANGE_SPEED:
        return
    if not (math.isfinite(item.lat) and -90.0 <= item.lat <= 90.0):
        raise MissionFileError(f"{where}: latitude {item.lat} out of range [-90, 90]")
    if not (math.isfinite(item.lon) and -180.0 <= item.lon <= 180.0):
        raise MissionFileError(f"{where}: longitude {item.lon} out of range [-180, 180]")
    if not math.isfinite(item.alt):
        raise MissionFileError(f"{where}: altitude {item.alt} is not finite")


def read(path: Path) -> MissionFile:
    """Read a .waypoints/.txt (WPL) or .plan file."""
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    text = _decode(path, data)
    if Path(path).suffix.lower() == ".plan":
        return _read_plan(path, text)
    return _read_wpl(path, text)


def _read_wpl(path: Path, text: str) -> MissionFile:
    lines = text.splitlines()
    if not lines or lines[0].strip() not in WPL_HEADERS:
        first = lines[0].strip() if lines else ""
        raise MissionFileError(f"{path}:1: header {first!r} is not 'QGC WPL 110'")
    header = lines[0].strip()
    out = MissionFile([])
    expected = 0
    for number, raw in enumerate(lines[1:], start=2):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        where = f"{path}:{number}"
        fields = line.split()
        if len(fields) != 12:
            raise MissionFileError(f"{where}: {len(fields)} fields, a WPL line has 12")
        seq = _number(fields[0], where)
        if seq != expected:
            raise MissionFileError(f"{where}: sequence number {fields[0]}, expected {expected}")
        expected += 1
        current = _integer(fields[1], "current", where, 1)
        frame = _integer(fields[2], "frame", where, 255)
        command = _integer(fields[3], "command", where, 65535)
        p = tuple(_number(f, where) for f in fields[4:8])
        lat, lon, alt = (_number(f, where) for f in fields[8:11])
        auto = _integer(fields[11], "autocontinue", where, 1)
        item = FileItem(frame, command, p, lat, lon, alt, auto)  # type: ignore[arg-type]
        _check_coords(item, where)
        if seq == 0 and _home_line(header, item, current, where, out):
            continue
        out.items.append(item)
    return out


def _home_line(header: str, item: FileItem, current: int, where: str, out: MissionFile) -> bool:
    """True if line 0 (``item``) is the planned home (the module docstring's rule);
    sets ``out.home`` and says what was decided in ``out.notes``."""
    if header == "QGC WPL 120":
        return False
    if header == "QGC WPL 110":
        if item.command not in HOME_LINE_COMMANDS:
            out.notes.append(f"{where}: line 0 is command {item.command}, not a planned home: "
                             "flown (QGroundControl would take it as home)")  # fmt: skip
            return False
    elif not (item.frame == FRAME_GLOBAL and current == 1):
        return False
    if item.lat == 0.0 and item.lon == 0.0:
        out.notes.append(f"{where}: line 0 is a planned home at 0,0 (none set): not flown")
        return True
    out.home = (item.lat, item.lon, item.alt)
    out.notes.append(f"{where}: line 0 is the planned home {item.lat:.7f},{item.lon:.7f} "
                     f"{item.alt:g} m: used as home, not flown")  # fmt: skip
    return True


def _read_plan(path: Path, text: str) -> MissionFile:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}:{exc.lineno}: not JSON: {exc.msg}") from None
    except RecursionError:
        raise MissionFileError(f"{path}: not a plan: JSON nested too deep") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = data.get("mission", {})
    if not isinstance(mission, dict):
        raise MissionFileError(f"{path}: 'mission' is {_kind(mission)}, not an object")
    out = MissionFile([])
    home = mission.get("plannedHomePosition")
    if home is not None:
        out.home = _home(home, f"{path}: plannedHomePosition")
    items = mission.get("items", [])
    if not isinstance(items, list):
        raise MissionFileError(f"{path}: mission 'items' is {_kind(items)}, not a list")
    for i, it in enumerate(items):
        where = f"{path}: mission item {i}"
        if not isinstance(it, dict):
            raise MissionFileError(f"{where}: {_kind(it)}, not an object")
        if it.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: {it.get('type')!r} items are not supported")
        raw = it.get("params", [])
        if not isinstance(raw, list) or len(raw) != 7:
            n = len(raw) if isinstance(raw, list) else _kind(raw)
            raise MissionFileError(f"{where}: params has {n} values, not 7")
        params = [_param(v, where) for v in raw]
        auto = it.get("autoContinue", True)
        if not isinstance(auto, bool):
            raise MissionFileError(f"{where}: autoContinue {auto!r} is not true or false")
        p4 = (params[0], params[1], params[2], params[3])
        item = FileItem(_integer(it.get("frame"), "frame", where, 255),
                        _integer(it.get("command"), "command", where, 65535), p4,
                        params[4], params[5], params[6], int(auto))  # fmt: skip
        _check_coords(item, where)
        out.items.append(item)
    return out


def _kind(value: object) -> str:
    return "null" if value is None else f"a {type(value).__name__} ({str(value)[:20]!r})"


def _param(value: object, where: str) -> float:
    """A plan parameter: a number, or null (unset, NaN)."""
    if value is None:
        return math.nan
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise MissionFileError(f"{where}: parameter {value!r} is not a number or null")
    try:
        return float(value)
    except OverflowError:  # an integer too large for a float
        raise MissionFileError(f"{where}: parameter {value!r} is out of range") from None


def _home(value: object, where: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise MissionFileError(f"{where}: not [lat, lon, alt]")
    lat, lon, alt = (_param(v, where) for v in value)
    ok = -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0 and math.isfinite(alt)
    if not ok:
        raise MissionFileError(f"{where}: {value!r} is not a position on Earth")
    return (lat, lon, alt)


def check_flyable(mission: MissionFile, path: Path | str) -> None:
    """Refuse a mission with no position item (nothing to fly, e.g. a header-only WPL)."""
    if not any(it.command in POSITION_COMMANDS for it in mission.items):
        n = len(mission.items)
        raise MissionFileError(f"{path}: no waypoint, takeoff or landing to fly ({n} items)")


def _planned_home(m: MissionFile) -> tuple[float, float, float]:
    return m.home if m.home else (Home().lat_deg, Home().lon_deg, Home().alt_m)


def write(path: Path, mission: MissionFile) -> None:
    """Write WPL (any suffix but .plan) or .plan. WPL: line 0 the planned home (the
    mission's, else PX4's default), the items from seq 1 (the module docstring)."""
    path = Path(path)
    if path.suffix.lower() == ".plan":
        text = _plan_text(mission)
    else:
        lat, lon, alt = _planned_home(mission)
        home = FileItem(FRAME_GLOBAL, NAV_WAYPOINT, (0.0, 0.0, 0.0, 0.0), lat, lon, alt)
        rows = ["QGC WPL 110"]
        for seq, it in enumerate([home, *mission.items]):
            p = "\t".join(f"{v:.8g}" for v in it.params)
            where = f"{it.lat:.10f}\t{it.lon:.10f}\t{it.alt:.6f}"
            head = f"{seq}\t{1 if seq == 0 else 0}\t{it.frame}\t{it.command}"
            rows.append(f"{head}\t{p}\t{where}\t{it.autocontinue}")
        text = "\n".join(rows) + "\n"
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def _plan_text(m: MissionFile) -> str:
    items = []
    for i, it in enumerate(m.items):
        params = [None if not math.isfinite(v) else v for v in (*it.params, it.lat, it.lon, it.alt)]
        items.append({
            "type": "SimpleItem", "command": it.command, "frame": it.frame, "params": params,
            "autoContinue": bool(it.autocontinue), "doJumpId": i + 1, "Altitude": it.alt,
            "AltitudeMode": 1, "AMSLAltAboveTerrain": None,
        })  # fmt: skip
    home = list(_planned_home(m))
    plan = {
        "fileType": "Plan", "version": 1, "groundStation": "dualswitch gcs",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2, "cruiseSpeed": 5,
                    "hoverSpeed": 5, "globalPlanAltitudeMode": 1, "plannedHomePosition": home,
                    "items": items},
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
    }  # fmt: skip
    return json.dumps(plan, indent=2) + "\n"


def make_mission(name: str, step_s: float = 0.5, home: Home | None = None) -> MissionFile:
    """The reference ``name`` as a mission (see the module docstring)."""
    home = home or Home()
    traj = make_trajectory(name)
    n = max(1, int(math.ceil(traj.duration_s / step_s)))
    t = np.minimum(np.arange(n + 1) * step_s, traj.duration_s)
    grid = traj.grid(t)
    ned = grid.x
    lat, lon, _ = pymap3d.ned2geodetic(ned[:, 0], ned[:, 1], ned[:, 2] * 0.0,
                                       home.lat_deg, home.lon_deg, home.alt_m)  # fmt: skip
    alt = -ned[:, 2]
    items = [FileItem(FRAME_RELATIVE, NAV_TAKEOFF, (0.0, 0.0, 0.0, math.nan),
                      float(lat[0]), float(lon[0]), float(alt[0]))]  # fmt: skip
    for k in range(1, n + 1):
        leg = float(np.linalg.norm(ned[k] - ned[k - 1]))
        dt = float(t[k] - t[k - 1])
        speed = max(0.1, leg / dt) if dt > 0 else 0.1
        items.append(FileItem(FRAME_MISSION, DO_CHANGE_SPEED, (1.0, round(speed, 3), -1.0, 0.0),
                              0.0, 0.0, 0.0))  # fmt: skip
        items.append(FileItem(FRAME_RELATIVE, NAV_WAYPOINT, (0.0, 0.0, 0.0, math.nan),
                              float(lat[k]), float(lon[k]), float(alt[k])))  # fmt: skip
    items.append(FileItem(FRAME_RELATIVE, NAV_LAND, (0.0, 0.0, 0.0, math.nan),
                          float(lat[-1]), float(lon[-1]), 0.0))  # fmt: skip
    return MissionFile(items, (home.lat_deg, home.lon_deg, home.alt_m),
                       [f"{traj.name}: {traj.description}; {n} legs of {step_s:g} s"])  # fmt: skip
