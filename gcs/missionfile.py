"""Mission files: QGC WPL 110 and QGroundControl .plan, read, written and made.

- WPL: first line ``QGC WPL 110`` (``100`` and ``PB 110`` are read too),
  then one item per line, 12 fields separated by tabs (or spaces):
  ``seq current frame command p1 p2 p3 p4 lat lon alt autocontinue``; ``#``
  lines are comments. A first item with frame 0 and current 1 is the planned
  home that QGroundControl and ArduPilot tools save: it is taken as home, not
  flown, and the reader says so.
- .plan: QGC's JSON (``fileType: Plan``), SimpleItems only.
- ``make_mission(name)``: a trajectory of the paper as a mission: a takeoff
  to its start altitude at its start point, then waypoints every ``step_s``
  seconds of the reference, each preceded by a DO_CHANGE_SPEED with that
  leg's mean speed, and a landing at its end. The scenario's disturbances (the
  T3 gust) are not in the file: they belong to the vehicle (``--scenario``).

Every error names the file and line and is a :class:`MissionFileError`.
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

__all__ = ["FileItem", "MissionFile", "MissionFileError", "make_mission", "read", "write"]

NAV_WAYPOINT, NAV_LAND, NAV_TAKEOFF, DO_CHANGE_SPEED = 16, 21, 22, 178
FRAME_MISSION, FRAME_GLOBAL, FRAME_RELATIVE = 2, 0, 3
WPL_HEADERS = ("QGC WPL 110", "QGC WPL 100", "QGC WPL PB 110")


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


def _number(text: str, where: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise MissionFileError(f"{where}: {text!r} is not a number") from None


def _check_coords(item: FileItem, where: str) -> None:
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
        text = Path(path).read_text()
    except OSError as exc:
        raise MissionFileError(f"{path}: cannot read: {exc.strerror or exc}") from None
    if Path(path).suffix.lower() == ".plan":
        return _read_plan(path, text)
    return _read_wpl(path, text)


def _read_wpl(path: Path, text: str) -> MissionFile:
    lines = text.splitlines()
    if not lines or lines[0].strip() not in WPL_HEADERS:
        first = lines[0].strip() if lines else ""
        raise MissionFileError(f"{path}:1: header {first!r} is not 'QGC WPL 110'")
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
        current, frame, command = (int(_number(f, where)) for f in fields[1:4])
        p = tuple(_number(f, where) for f in fields[4:8])
        lat, lon, alt = (_number(f, where) for f in fields[8:11])
        auto = int(_number(fields[11], where))
        item = FileItem(frame, command, p, lat, lon, alt, auto)  # type: ignore[arg-type]
        _check_coords(item, where)
        if seq == 0 and frame == FRAME_GLOBAL and current == 1:
            out.home = (lat, lon, alt)
            out.notes.append(f"{where}: item 0 is a planned home (frame 0, current 1): "
                             "used as home, not flown")  # fmt: skip
            continue
        out.items.append(item)
    return out


def _read_plan(path: Path, text: str) -> MissionFile:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise MissionFileError(f"{path}:{exc.lineno}: not JSON: {exc.msg}") from None
    if not isinstance(data, dict) or data.get("fileType") != "Plan":
        raise MissionFileError(f"{path}: not a QGroundControl plan (fileType is not 'Plan')")
    mission = data.get("mission", {})
    out = MissionFile([])
    home = mission.get("plannedHomePosition")
    if isinstance(home, list) and len(home) == 3:
        out.home = (float(home[0]), float(home[1]), float(home[2]))
    for i, it in enumerate(mission.get("items", [])):
        where = f"{path}: mission item {i}"
        if it.get("type") != "SimpleItem":
            raise MissionFileError(f"{where}: {it.get('type')!r} items are not supported")
        params = [math.nan if v is None else float(v) for v in it.get("params", [])]
        if len(params) != 7:
            raise MissionFileError(f"{where}: params has {len(params)} values, not 7")
        auto = int(bool(it.get("autoContinue", True)))
        p4 = (params[0], params[1], params[2], params[3])
        item = FileItem(int(it["frame"]), int(it["command"]), p4, params[4], params[5],
                        params[6], auto)  # fmt: skip
        _check_coords(item, where)
        out.items.append(item)
    return out


def write(path: Path, mission: MissionFile) -> None:
    """Write WPL (any suffix but .plan) or .plan; seq 0 is the first item (PX4 style)."""
    path = Path(path)
    if path.suffix.lower() == ".plan":
        text = _plan_text(mission)
    else:
        rows = ["QGC WPL 110"]
        for seq, it in enumerate(mission.items):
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
    home = list(m.home) if m.home else [Home().lat_deg, Home().lon_deg, Home().alt_m]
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
