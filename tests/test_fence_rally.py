"""Fence and rally lists (checks, geometry, files), the flight order of DO_JUMP, and the new
mission items' checks: plain classes, no SITL.

- ``STATE/fence.json`` and ``rally.json`` read by the mission server: whatever is on
  disk (Hypothesis: any JSON value shaped like ours, any bytes), the autopilot starts
  with a list that passes the upload checks, or with none and the file set aside as
  ``.corrupt`` with one line.
- :class:`FenceAreas`: PX4's rule (inside one inclusion area if there is any, inside
  no exclusion area), with the signed distance the failsafe's clearing margin uses.
- :func:`flight_order`: repeat counts, nested jumps, a start on a jump.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from json_values import any_json, mostly

from autopilot.control.types import State
from autopilot.flight.fence import (
    CIRCLE_IN,
    CIRCLE_OUT,
    FENCE_TYPE,
    POLY_IN,
    POLY_OUT,
    RALLY_POINT,
    RALLY_TYPE,
    FenceAreas,
    rally_points,
    validate_fence,
    validate_rally,
)
from autopilot.flight.manager import FlightManager
from autopilot.flight.mission import (
    ACCEPTED,
    INVALID,
    INVALID_PARAM1,
    INVALID_PARAM2,
    INVALID_PARAM5_X,
    INVALID_PARAM7,
    UNSUPPORTED_FRAME,
    MissionItem,
    MissionServer,
    validate,
)
from autopilot.flight.modes import Mode, Request
from autopilot.flight.sequence import Jump, flight_order, resolve
from mavcontract.geodesy import ned_to_geodetic
from mavcontract.presets import Home

HOME = Home()
NAN = math.nan


def _at(north: float, east: float) -> tuple[int, int]:
    lat, lon, _ = ned_to_geodetic(np.array([north, east, 0.0]), HOME)
    return int(round(lat * 1e7)), int(round(lon * 1e7))


def _item(seq: int, command: int, north: float = 0.0, east: float = 0.0, p1: float = 0.0,
          frame: int = 5, z: float = 0.0) -> MissionItem:  # fmt: skip
    x, y = _at(north, east)
    return MissionItem(seq, frame, command, 0, 1, (p1, 0.0, 0.0, 0.0), x, y, z)


def _square(seq0: int, command: int, half: float, n0: float = 0.0) -> list[MissionItem]:
    corners = [(-half, -half), (-half, half), (half, half), (half, -half)]
    return [_item(seq0 + i, command, n0 + n, e, 4) for i, (n, e) in enumerate(corners)]


# -- checks ---------------------------------------------------------------------------------
def test_fence_checks() -> None:
    assert validate_fence(_square(0, POLY_IN, 10) + [_item(4, CIRCLE_OUT, 3, 3, 2.0)]) == (
        ACCEPTED, "ok")  # fmt: skip
    assert validate_fence(_square(0, POLY_IN, 10)[:3])[0] == INVALID  # 4 promised, 3 sent
    two = [_item(i, POLY_IN, i, 0, 2) for i in range(2)]
    assert validate_fence(two)[0] == INVALID_PARAM1  # fewer than 3 vertices
    assert validate_fence([_item(0, CIRCLE_IN, p1=0.0)])[0] == INVALID_PARAM1
    assert validate_fence([_item(0, CIRCLE_IN, p1=5.0, frame=1)])[0] == UNSUPPORTED_FRAME
    assert validate_fence([_item(0, 16, p1=5.0)])[0] != ACCEPTED  # a waypoint is no fence
    assert validate_rally([_item(0, RALLY_POINT, 5, 5, frame=6, z=10.0)]) == (ACCEPTED, "ok")
    assert validate_rally([_item(0, RALLY_POINT, z=NAN)])[0] == INVALID_PARAM7


def test_new_mission_items_checks() -> None:
    wp = _item(0, 16, 5, 0, frame=6, z=5.0)

    def code(it: MissionItem, *more: MissionItem) -> int:
        return validate([wp, it, *more])[0]

    def cmd(command: int, *p: float, z: float = 0.0) -> MissionItem:
        params = tuple(p) + (0.0,) * (4 - len(p))
        return MissionItem(1, 2, command, 0, 1, params, 0, 0, z)  # type: ignore[arg-type]

    assert code(cmd(93, 3.0)) == ACCEPTED
    assert code(cmd(93, -1.0)) == INVALID_PARAM1  # a time of day: not supported
    assert code(cmd(177, 0, 2)) == ACCEPTED
    assert code(cmd(177, 1, 2)) == INVALID_PARAM1  # onto itself
    assert code(cmd(177, 0, -1)) == INVALID_PARAM2
    assert code(cmd(177, 0, 65535)) == INVALID  # unrolls past MAX_ORDER items
    assert code(cmd(187, 0.5, NAN, -1.0, 1.0)) == ACCEPTED
    assert code(cmd(187, 1.5)) == INVALID_PARAM1
    assert code(cmd(187, 0.5, z=1.0)) == INVALID_PARAM7
    assert code(cmd(400, 0)) == ACCEPTED and code(cmd(400, 2)) == INVALID_PARAM1
    # AMSL frame 0/5: the altitude above home is what the checks see
    amsl = MissionItem(1, 0, 16, 0, 1, (0, 0, 0, 0), *_at(5, 5), HOME.alt_m + 5.0)
    assert code(amsl) == ACCEPTED
    below = MissionItem(1, 5, 16, 0, 1, (0, 0, 0, 0), *_at(5, 5), HOME.alt_m - 1.0)
    assert code(below) == 12  # INVALID_PARAM7: below home
    assert code(MissionItem(1, 1, 16, 0, 1, (0, 0, 0, 0), 0, 0, 5.0)) == UNSUPPORTED_FRAME
    assert INVALID_PARAM5_X == 10


# -- geometry -------------------------------------------------------------------------------
def test_fence_areas_follow_px4s_rule() -> None:
    # an inclusion square of 20 m about home, a hole (exclusion circle of 3 m) at (5, 5),
    # and a second inclusion circle 40 m north
    items = _square(0, POLY_IN, 10) + [_item(4, CIRCLE_OUT, 5, 5, 3.0),
                                       _item(5, CIRCLE_IN, 40, 0, 5.0)]  # fmt: skip
    areas = FenceAreas(items, HOME)
    v = areas.violation_m
    # at home: 10 m inside the square, 7.07 - 3 m from the hole: the nearer counts
    assert v(np.array([0.0, 0.0, -5.0])) == pytest.approx(3.0 - math.sqrt(50), abs=0.05)
    assert v(np.array([-5.0, -5.0, -5.0])) == pytest.approx(-5.0, abs=0.05)
    assert v(np.array([13.0, 0.0, -5.0])) == pytest.approx(3.0, abs=0.05)  # 3 m outside
    assert v(np.array([5.0, 5.0, -5.0])) == pytest.approx(3.0, abs=0.05)  # in the hole
    assert v(np.array([41.0, 0.0, -5.0])) < 0.0  # inside the other inclusion area
    assert FenceAreas([], HOME).violation_m(np.zeros(3)) == -math.inf
    only_out = FenceAreas([_item(0, CIRCLE_OUT, 0, 0, 2.0)], HOME).violation_m
    assert only_out(np.array([10.0, 0.0, 0.0])) < 0.0  # no inclusion area: anywhere else


def test_rtl_goes_to_the_nearest_of_home_and_rally() -> None:
    rally = rally_points([_item(0, RALLY_POINT, 30, 0, frame=6, z=0.0),
                          _item(1, RALLY_POINT, -50, 0, frame=6, z=0.0)], HOME)  # fmt: skip
    assert np.allclose(rally[0][:2], [30.0, 0.0], atol=0.05)
    mgr = FlightManager(3.0, 3.0, 5.0)
    mgr.rally = rally
    for north, expect in ((20.0, 30.0), (10.0, 0.0), (-30.0, -50.0)):
        mgr.mode = Mode.HOLD
        state = State.of([north, 0.0, -5.0], [0, 0, 0], [0, 0, 0, 1], [0, 0, 0])
        assert mgr.request(Request.RTL, 0.0, state) is None
        end, t = None, 0.0
        while mgr.mode is Mode.RTL:  # the last reference of the return is where it lands
            ref, report = mgr.reference(t, state)
            end = ref.x if report.mode_changed is None else end
            t += 0.5
        assert end is not None and end[0] == pytest.approx(expect, abs=0.1), (north, end)


# -- flight order ---------------------------------------------------------------------------
def test_flight_order() -> None:
    j = Jump
    # 0 1 2 J(1, x2) 4: items 1-2 three times
    assert flight_order([None, None, None, j(1, 2), None]) == [0, 1, 2, 1, 2, 1, 2, 4]
    assert flight_order([None, j(0, 0), None]) == [0, 2]  # repeat 0: passed over
    # nested: inner J(1, x1) inside outer J(0, x1): the inner counter is kept (PX4)
    assert flight_order([None, None, j(1, 1), j(0, 1)]) == [0, 1, 1, 0, 1]
    # a start on a jump follows it without counting
    assert resolve([None, None, j(0, 1)], 2) == 0
    assert flight_order([None, None, j(0, 1)], start=2) == [0, 1, 0, 1]


# -- the files ------------------------------------------------------------------------------
JSON = any_json(text=5, items=4, leaves=12)


def _mostly(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return mostly(valid, JSON)


ROW = st.fixed_dictionaries({
    "frame": _mostly(st.sampled_from([0, 3, 5, 6])),
    "command": _mostly(st.sampled_from([POLY_IN, POLY_OUT, CIRCLE_IN, CIRCLE_OUT, RALLY_POINT])),
    "current": _mostly(st.integers(0, 1)), "autocontinue": _mostly(st.integers(0, 1)),
    "params": _mostly(st.lists(_mostly(st.none() | st.floats(0.0, 50.0)), min_size=4,
                               max_size=4)),
    "x": _mostly(st.integers(473_970_000, 473_990_000)),
    "y": _mostly(st.integers(85_440_000, 85_470_000)),
    "z": _mostly(st.none() | st.floats(0.0, 50.0)),
})  # fmt: skip


@st.composite
def stored_lists(draw: st.DrawFn) -> Any:
    rows = [dict(r, seq=draw(_mostly(st.just(i))))
            for i, r in enumerate(draw(st.lists(ROW, max_size=6)))]  # fmt: skip
    doc = {"current": draw(_mostly(st.integers(0, max(0, len(rows) - 1)))), "items": rows}
    return draw(_mostly(st.just(doc)))


def _start(path: Path, raw: bytes, mission_type: int) -> None:
    """A fence or rally server on ``path`` holding ``raw`` never raises, says at most one
    line, and holds a list the upload checks accept, or none (the file set aside)."""
    check = validate_fence if mission_type == FENCE_TYPE else validate_rally
    path.write_bytes(raw)
    server = MissionServer(path=path, mission_type=mission_type, validator=check)
    assert len(server.notes) <= 1 and all("\n" not in n for n in server.notes)
    if server.items:
        assert check(server.items) == (ACCEPTED, "ok")
        assert path.read_bytes() == raw
        if mission_type == FENCE_TYPE:  # and its geometry is usable
            assert not math.isnan(FenceAreas(server.items, HOME).violation_m(np.zeros(3)))
    elif server.notes and "ignored" in server.notes[0]:
        assert not path.exists()
        assert path.with_name(path.name + ".corrupt").read_bytes() == raw


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=stored_lists(), mission_type=st.sampled_from([FENCE_TYPE, RALLY_TYPE]))
def test_any_json_gives_a_usable_list_or_none(
    tmp_path_factory: pytest.TempPathFactory, value: Any, mission_type: int
) -> None:
    name = "fence.json" if mission_type == FENCE_TYPE else "rally.json"
    _start(tmp_path_factory.mktemp("state") / name, json.dumps(value).encode(), mission_type)


@settings(max_examples=100, deadline=None)
@given(raw=st.binary(max_size=400), mission_type=st.sampled_from([FENCE_TYPE, RALLY_TYPE]))
def test_any_bytes_give_a_list_or_none(
    tmp_path_factory: pytest.TempPathFactory, raw: bytes, mission_type: int
) -> None:
    _start(tmp_path_factory.mktemp("state") / "list.json", raw, mission_type)


def test_a_saved_fence_comes_back(tmp_path: Path) -> None:
    items = _square(0, POLY_OUT, 5) + [_item(4, CIRCLE_IN, 0, 0, 30.0)]
    path = tmp_path / "fence.json"
    first = MissionServer(path=path, mission_type=FENCE_TYPE, validator=validate_fence)
    first._replace(items, 0)
    again = MissionServer(path=path, mission_type=FENCE_TYPE, validator=validate_fence)
    assert again.items == items and again.notes == ["fence of 5 items restored"]
