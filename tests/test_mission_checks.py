"""Mission validation (every check with its MISSION_ACK code) and the mission file."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace

import pytest

from autopilot.flight import mission as ms
from autopilot.flight.mission import Limits, MissionItem, MissionServer, validate

HOME = (473977420, 85455940)  # degE7
LIMITS = Limits(first_m=900.0, leg_m=900.0)
E7_PER_M = 1e7 / 111_120.0  # degE7 of latitude per metre (north)


def _item(seq: int, north_m: float = 0.0, command: int = ms.NAV_WAYPOINT, z: float = 5.0,
          frame: int = 6, p1: float = 0.0, p2: float = 0.5) -> MissionItem:  # fmt: skip
    return MissionItem(seq, frame, command, 0, 1, (p1, p2, 0.0, math.nan),
                       HOME[0] + int(north_m * E7_PER_M), HOME[1], z)  # fmt: skip


def _good() -> list[MissionItem]:
    return [
        _item(0, 0, ms.NAV_TAKEOFF),
        _item(1, 100),
        _item(2, 900),
        _item(3, 900, ms.NAV_LAND, 0),
    ]


# (message, seq to change, replacement fields, expected MAV_MISSION_RESULT, words)
CASES = [
    ("unsupported command", 1, {"command": 183}, ms.UNSUPPORTED, "not supported"),
    ("body frame", 1, {"frame": 8}, ms.UNSUPPORTED_FRAME, "frame"),
    ("latitude out of range", 1, {"x": 910_000_000}, ms.INVALID_PARAM5_X, "latitude"),
    ("longitude out of range", 1, {"y": 1_810_000_000}, ms.INVALID_PARAM6_Y, "longitude"),
    ("NaN altitude", 1, {"z": math.nan}, ms.INVALID_PARAM7, "altitude"),
    ("below home", 1, {"z": -2.0}, ms.INVALID_PARAM7, "below home"),
    ("NaN hold time", 1, {"params": (math.nan, 0.5, 0.0, 0.0)}, ms.INVALID_PARAM1, "hold"),
    ("infinite acceptance radius", 1, {"params": (0.0, math.inf, 0.0, 0.0)}, ms.INVALID_PARAM2,
     "acceptance"),
    ("speed 0", 1, {"command": ms.DO_CHANGE_SPEED, "params": (1.0, 0.0, -1.0, 0.0)}, ms.INVALID,
     "speed"),
    ("takeoff mid-mission", 2, {"command": ms.NAV_TAKEOFF}, ms.INVALID, "first position item"),
    ("leg over MIS_DIST_WPS", 2, {"x": HOME[0] + int(1100 * E7_PER_M)}, ms.INVALID_PARAM5_X,
     "MIS_DIST_WPS"),
    ("first item over MIS_DIST_1WP", 0, {"x": HOME[0] + int(950 * E7_PER_M)},
     ms.INVALID_PARAM5_X, "MIS_DIST_1WP"),
]  # fmt: skip


def test_good_mission_accepted() -> None:
    assert validate(_good(), HOME, LIMITS) == (ms.ACCEPTED, "ok")


@pytest.mark.parametrize(("msg", "seq", "change", "code", "words"), CASES)
def test_invalid_mission(msg: str, seq: int, change: dict[str, object], code: int,
                         words: str) -> None:  # fmt: skip
    items = _good()
    items[seq] = dataclasses.replace(items[seq], **change)  # type: ignore[arg-type]
    got, reason = validate(items, HOME, LIMITS)
    assert got == code and words in reason, f"{msg}: {got} {reason}"


def test_no_space_and_zero_limits_disable_distance_checks() -> None:
    many = [_item(i) for i in range(ms.MAX_ITEMS + 1)]
    assert validate(many)[0] == ms.NO_SPACE
    far = [_item(0, 5000), _item(1, 20000)]
    assert validate(far, HOME, Limits())[0] == ms.ACCEPTED
    assert validate(far, HOME, LIMITS)[0] == ms.INVALID_PARAM5_X


def _upload(server: MissionServer, items: list[MissionItem]) -> int:
    peer = (255, 190)
    server.on_count(SimpleNamespace(count=len(items), mission_type=0), peer, 0.0)
    out: list = []  # type: ignore[type-arg]
    for it in items:
        msg = SimpleNamespace(
            seq=it.seq,
            frame=it.frame,
            command=it.command,
            current=it.current,
            autocontinue=it.autocontinue,
            param1=it.params[0],
            param2=it.params[1],
            param3=it.params[2],
            param4=it.params[3],
            x=it.x,
            y=it.y,
            z=it.z,
            get_type=lambda: "MISSION_ITEM_INT",
        )
        out = server.on_item(msg, peer, 0.0)
    return int(out[-1][1]["type"])


def _same(a: list[MissionItem], b: list[MissionItem]) -> bool:
    def key(it: MissionItem) -> tuple:  # type: ignore[type-arg]
        return (
            it.seq,
            it.frame,
            it.command,
            it.x,
            it.y,
            it.z,
            [p if p == p else None for p in it.params],
        )

    return [key(x) for x in a] == [key(x) for x in b]


def test_mission_file_survives_a_restart_and_is_atomic(tmp_path: Path) -> None:
    path = tmp_path / "mission.json"
    first = MissionServer(HOME, lambda: LIMITS, path)
    assert first.items == [] and first.notes == []
    assert _upload(first, _good()) == ms.ACCEPTED
    assert not list(tmp_path.glob("*.tmp"))  # written, then renamed
    again = MissionServer(HOME, lambda: LIMITS, path)
    assert _same(again.items, _good()) and again.version == 1
    assert again.notes == ["mission of 4 items restored"]
    bad = _good()
    bad[2] = dataclasses.replace(bad[2], command=183)
    assert _upload(again, bad) == ms.UNSUPPORTED  # refused: the file keeps the old mission
    assert _same(MissionServer(HOME, lambda: LIMITS, path).items, _good())


@pytest.mark.parametrize(("msg", "text"), [
    ("not JSON", "{{{ half a file"),
    ("wrong shape", json.dumps([1, 2, 3])),
    ("item without fields", json.dumps({"items": [{"seq": 0}]})),
    ("out of sequence", json.dumps({"items": [dict(seq=1, frame=6, command=16, current=0,
                                                   autocontinue=1, params=[0, 0, 0, 0], x=HOME[0],
                                                   y=HOME[1], z=5.0)]})),
    ("valid JSON, invalid mission", json.dumps({"items": [dict(seq=0, frame=6, command=16,
                                                               current=0, autocontinue=1,
                                                               params=[0, 0, 0, 0], x=HOME[0],
                                                               y=HOME[1], z=-50.0)]})),
])  # fmt: skip
def test_corrupt_mission_file_is_reported_and_ignored(tmp_path: Path, msg: str, text: str) -> None:
    path = tmp_path / "mission.json"
    path.write_text(text)
    server = MissionServer(HOME, lambda: LIMITS, path)
    assert server.items == [], msg
    assert len(server.notes) == 1 and "ignored" in server.notes[0], msg


# -- the geofence and the hard limits hold whatever MIS_DIST_1WP / MIS_DIST_WPS say ------

FENCE = Limits(first_m=0.0, leg_m=0.0, fence_hor_m=1000.0, fence_ver_m=120.0)  # MIS_DIST off


@pytest.mark.parametrize(("msg", "limits", "change", "code", "words"), [
    ("the issue's waypoint at lat 90 / lon 180, distance checks off", FENCE,
     {"x": 900_000_000, "y": 1_800_000_000}, ms.INVALID_PARAM5_X, "> GF_MAX_HOR_DIST"),
    ("outside the horizontal fence", FENCE, {"x": HOME[0] + int(1500 * E7_PER_M)},
     ms.INVALID_PARAM5_X, "> GF_MAX_HOR_DIST 1000"),
    ("above the vertical fence", FENCE, {"z": 150.0}, ms.INVALID_PARAM7,
     "> GF_MAX_VER_DIST 120"),
    ("fence off: the antipode is beyond the hard limit", Limits(),
     {"x": -HOME[0], "y": HOME[1] - 1_800_000_000}, ms.INVALID_PARAM5_X, "hard limit"),
    ("fence off: 200 km away is beyond the hard limit", Limits(),
     {"x": HOME[0] + int(200_000 * E7_PER_M)}, ms.INVALID_PARAM5_X, "hard limit"),
])  # fmt: skip
def test_outside_the_fence_or_the_hard_limits_is_refused(
    msg: str, limits: Limits, change: dict[str, object], code: int, words: str
) -> None:
    items = _good()
    items[2] = dataclasses.replace(items[2], **change)  # type: ignore[arg-type]
    got, reason = validate(items, HOME, limits)
    assert got == code and words in reason, f"{msg}: {got} {reason}"


def test_inside_the_fence_is_accepted_with_the_distance_checks_off() -> None:
    assert validate(_good(), HOME, FENCE) == (ms.ACCEPTED, "ok")  # 900 m out, 5 m up
    on_edge = _good()
    on_edge[2] = dataclasses.replace(on_edge[2], z=120.0)
    assert validate(on_edge, HOME, FENCE)[0] == ms.ACCEPTED


def test_every_fence_reason_fits_one_statustext() -> None:
    far = dataclasses.replace(_good()[2], seq=1999, x=-HOME[0], y=HOME[1] - 1_800_000_000)
    high = dataclasses.replace(far, x=HOME[0], y=HOME[1], z=9999.0)
    for items, limits in (([far], FENCE), ([far], Limits()), ([high], FENCE)):
        code, reason = validate(items, HOME, limits)
        assert code != ms.ACCEPTED and len(reason) <= 50, reason


def test_limits_come_from_the_parameters() -> None:
    values = {"MIS_DIST_1WP": 1.0, "MIS_DIST_WPS": 2.0, "GF_MAX_HOR_DIST": 3.0,
              "GF_MAX_VER_DIST": 4.0}  # fmt: skip
    assert Limits.from_params(values.__getitem__) == Limits(1.0, 2.0, 3.0, 4.0)
