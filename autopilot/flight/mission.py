"""Mission items, their validation, and the vehicle side of the MAVLink mission protocol.

Supported items (any other command: MAV_MISSION_UNSUPPORTED; the old mission stays):

=====================  =====  =========================================
command                id     frame
=====================  =====  =========================================
NAV_WAYPOINT           16     GLOBAL_RELATIVE_ALT(_INT) 3/6 (p1 hold s, p2 acceptance m)
NAV_LOITER_TIME        19     3/6 (p1 seconds)
NAV_RETURN_TO_LAUNCH   20     any
NAV_LAND               21     3/6
NAV_TAKEOFF            22     3/6
DO_CHANGE_SPEED        178    any (p2 m/s)
=====================  =====  =========================================

Upload (GCS -> vehicle): MISSION_COUNT; the vehicle asks MISSION_REQUEST_INT
for each seq (re-asking after ``REQUEST_RETRY_S``, ``MAX_RETRIES`` times),
then answers MISSION_ACK. The new list replaces the old one only when it is
complete and valid: a failed, cancelled or timed-out upload leaves the old
mission exactly as it was. A second uploader during an upload gets DENIED.
Download: MISSION_REQUEST_LIST -> MISSION_COUNT -> MISSION_ITEM_INT per request.
No I/O here: :class:`MissionServer` returns the messages to send.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

__all__ = ["MissionItem", "MissionServer", "validate"]

NAV_WAYPOINT, NAV_LOITER_TIME, NAV_RTL, NAV_LAND, NAV_TAKEOFF = 16, 19, 20, 21, 22
DO_CHANGE_SPEED = 178
NAV_COMMANDS = {NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_TAKEOFF}
SUPPORTED = NAV_COMMANDS | {NAV_RTL, DO_CHANGE_SPEED}
RELATIVE_FRAMES = {3, 6}  # MAV_FRAME_GLOBAL_RELATIVE_ALT, ..._INT
MAX_ITEMS = 2000
REQUEST_RETRY_S = 0.25
MAX_RETRIES = 5

# MAV_MISSION_RESULT
ACCEPTED, ERROR, UNSUPPORTED_FRAME, UNSUPPORTED, NO_SPACE, INVALID = 0, 1, 2, 3, 4, 5
INVALID_PARAM1, INVALID_PARAM5_X, INVALID_PARAM6_Y, INVALID_PARAM7 = 6, 10, 11, 12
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


def _degE7(value: float) -> int:
    if not math.isfinite(value) or abs(value) > 1e3:
        return 2**31 - 1  # out of range on purpose: validation reports it
    return int(round(value * 1e7))


def validate(items: list[MissionItem]) -> tuple[int, str]:
    """(MAV_MISSION_RESULT, reason) for a complete list; ACCEPTED if it can be flown."""
    if len(items) > MAX_ITEMS:
        return NO_SPACE, f"{len(items)} items, at most {MAX_ITEMS}"
    for it in items:
        where = f"item {it.seq}"
        if it.command not in SUPPORTED:
            return UNSUPPORTED, f"{where}: command {it.command} is not supported"
        if it.command in NAV_COMMANDS:
            if it.frame not in RELATIVE_FRAMES:
                return UNSUPPORTED_FRAME, f"{where}: frame {it.frame} (use 3 or 6)"
            if not -900_000_000 <= it.x <= 900_000_000:
                return INVALID_PARAM5_X, f"{where}: latitude out of range"
            if not -1_800_000_000 <= it.y <= 1_800_000_000:
                return INVALID_PARAM6_Y, f"{where}: longitude out of range"
            if not math.isfinite(it.z) or not -1000.0 <= it.z <= 10000.0:
                return INVALID_PARAM7, f"{where}: altitude {it.z} out of range"
        p1 = it.params[0]
        if it.command in (NAV_WAYPOINT, NAV_LOITER_TIME) and not (
            math.isfinite(p1) and 0.0 <= p1 <= 3600.0
        ):
            return INVALID_PARAM1, f"{where}: hold/loiter time {p1} out of range"
        if it.command == DO_CHANGE_SPEED and not (
            math.isfinite(it.params[1]) and 0.0 < it.params[1] <= 30.0
        ):
            return INVALID, f"{where}: speed {it.params[1]} m/s out of range (0, 30]"
    return ACCEPTED, "ok"


@dataclass
class _Upload:
    peer: tuple[int, int]
    count: int
    items: list[MissionItem] = field(default_factory=list)
    last_request: float = 0.0
    retries: int = 0


class MissionServer:
    """The vehicle side of the mission protocol (mission_type 0 only)."""

    def __init__(self) -> None:
        self.items: list[MissionItem] = []
        self.current = 0
        self.upload: _Upload | None = None
        self.version = 0  # bumps when a new mission replaces the old one
        self.last_result = ""

    # each handler returns a list of (message name, kwargs) to send to the peer
    def on_count(self, m: Any, peer: tuple[int, int], now: float) -> list[tuple[str, dict]]:
        if getattr(m, "mission_type", 0) != 0:
            return [_ack(peer, UNSUPPORTED, m.mission_type)]
        if self.upload is not None and self.upload.peer != peer:
            return [_ack(peer, DENIED)]
        if m.count == 0:
            self.items, self.current, self.upload = [], 0, None
            self.version += 1
            self.last_result = "mission cleared"
            return [_ack(peer, ACCEPTED)]
        if m.count > MAX_ITEMS:
            return [_ack(peer, NO_SPACE)]
        self.upload = _Upload(peer, int(m.count), last_request=now)
        return [_request(peer, 0)]

    def on_item(self, m: Any, peer: tuple[int, int], now: float) -> list[tuple[str, dict]]:
        up = self.upload
        if up is None or up.peer != peer:
            return []
        if m.seq != len(up.items):
            return [_request(peer, len(up.items))] if m.seq > len(up.items) else []
        up.items.append(MissionItem.from_msg(m))
        up.retries, up.last_request = 0, now
        if len(up.items) < up.count:
            return [_request(peer, len(up.items))]
        self.upload = None
        code, reason = validate(up.items)
        if code == ACCEPTED:
            self.items = [it for it in up.items]
            self.current = next((i for i, it in enumerate(self.items) if it.current), 0)
            self.version += 1
        self.last_result = reason if code else f"mission of {len(up.items)} items accepted"
        return [_ack(peer, code)]

    def tick(self, now: float) -> list[tuple[str, dict]]:
        """Re-request a missing item, or give up after ``MAX_RETRIES``."""
        up = self.upload
        if up is None or now - up.last_request < REQUEST_RETRY_S:
            return []
        if up.retries >= MAX_RETRIES:
            self.upload = None
            self.last_result = "mission upload timed out: old mission kept"
            return [_ack(up.peer, OPERATION_CANCELLED)]
        up.retries += 1
        up.last_request = now
        return [_request(up.peer, len(up.items))]

    def on_request_list(self, m: Any, peer: tuple[int, int]) -> list[tuple[str, dict]]:
        if getattr(m, "mission_type", 0) != 0:
            return [("mission_count", dict(target_system=peer[0], target_component=peer[1],
                                           count=0, mission_type=m.mission_type))]  # fmt: skip
        return [("mission_count", dict(target_system=peer[0], target_component=peer[1],
                                       count=len(self.items), mission_type=0))]  # fmt: skip

    def on_request(self, m: Any, peer: tuple[int, int], as_int: bool) -> list[tuple[str, dict]]:
        if not 0 <= m.seq < len(self.items):
            return [_ack(peer, INVALID_SEQUENCE)]
        it = self.items[m.seq]
        common = dict(target_system=peer[0], target_component=peer[1], seq=it.seq,
                      frame=it.frame, command=it.command,
                      current=1 if it.seq == self.current else 0, autocontinue=it.autocontinue,
                      param1=it.params[0], param2=it.params[1], param3=it.params[2],
                      param4=it.params[3], z=it.z, mission_type=0)  # fmt: skip
        if as_int:
            return [("mission_item_int", dict(common, x=it.x, y=it.y))]
        return [("mission_item", dict(common, x=it.x * 1e-7, y=it.y * 1e-7))]

    def on_clear(self, m: Any, peer: tuple[int, int]) -> list[tuple[str, dict]]:
        self.items, self.current = [], 0
        self.version += 1
        return [_ack(peer, ACCEPTED)]

    def set_current(self, seq: int) -> bool:
        if not 0 <= seq < len(self.items):
            return False
        self.current = seq
        return True


def _ack(peer: tuple[int, int], code: int, mission_type: int = 0) -> tuple[str, dict]:
    return ("mission_ack", dict(target_system=peer[0], target_component=peer[1], type=code,
                                mission_type=mission_type))  # fmt: skip


def _request(peer: tuple[int, int], seq: int) -> tuple[str, dict]:
    return ("mission_request_int", dict(target_system=peer[0], target_component=peer[1],
                                        seq=seq, mission_type=0))  # fmt: skip
