"""The stored mission (``STATE/mission.json``): whatever is on disk, the autopilot starts,
with the mission it saved or with none and one line; what it saves, it reads back."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from json_values import any_json, mostly  # noqa: E402

from autopilot.flight.mission import (  # noqa: E402
    ACCEPTED,
    DO_CHANGE_SPEED,
    NAV_LAND,
    NAV_LOITER_TIME,
    NAV_RTL,
    NAV_TAKEOFF,
    NAV_WAYPOINT,
    Limits,
    MissionItem,
    MissionServer,
    mission_from_json,
    validate,
)
from gcs.link import connect, download_mission, upload_mission  # noqa: E402
from gcs.missionfile import make_mission  # noqa: E402

HOME = (473977420, 85455940)  # PX4's SITL home [degE7]
LIMITS = Limits(900.0, 900.0)

JSON = any_json(text=5, items=4, leaves=12)


def _mostly(valid: st.SearchStrategy[Any]) -> st.SearchStrategy[Any]:
    return mostly(valid, JSON)


PARAM = st.none() | st.floats(0.0, 20.0)
ROW = st.fixed_dictionaries({
    "frame": _mostly(st.sampled_from([3, 6])),
    "command": _mostly(st.sampled_from([NAV_TAKEOFF, NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND,
                                        NAV_RTL, DO_CHANGE_SPEED])),
    "current": _mostly(st.integers(0, 1)), "autocontinue": _mostly(st.integers(0, 1)),
    "params": _mostly(st.lists(_mostly(PARAM), min_size=4, max_size=4)),
    "x": _mostly(st.integers(HOME[0] - 20_000, HOME[0] + 20_000)),
    "y": _mostly(st.integers(HOME[1] - 20_000, HOME[1] + 20_000)),
    "z": _mostly(st.floats(0.0, 50.0)),
})  # fmt: skip


@st.composite
def stored_missions(draw: st.DrawFn) -> Any:
    """Mission files as we write them, with any field (or the whole) possibly garbage."""
    rows = [
        dict(r, seq=draw(_mostly(st.just(i))))
        for i, r in enumerate(draw(st.lists(ROW, max_size=5)))
    ]
    doc: dict[str, Any] = {"current": draw(_mostly(st.integers(0, max(0, len(rows) - 1)))),
                           "items": rows}  # fmt: skip
    if draw(st.integers(0, 9)) == 0:
        doc[draw(st.text(max_size=3))] = draw(JSON)
    return draw(_mostly(st.just(doc)))


def _check_start(path: Path, raw: bytes) -> MissionServer:
    """Start a mission server on ``path`` holding ``raw``: it never raises, says at most one
    line, and either holds a mission that passes the upload checks or none (file set aside)."""
    path.write_bytes(raw)
    server = MissionServer(HOME, lambda: LIMITS, path)
    assert len(server.notes) <= 1 and all("\n" not in n for n in server.notes)
    if server.items:
        assert server.check() == (ACCEPTED, "ok")
        assert 0 <= server.current < len(server.items) and path.read_bytes() == raw
    elif server.notes and "ignored" in server.notes[0]:
        assert not path.exists()
        assert path.with_name("mission.json.corrupt").read_bytes() == raw
        assert "mission.json" in server.notes[0]
    return server


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(value=stored_missions())
def test_any_json_value_gives_a_flyable_mission_or_none(
    tmp_path_factory: pytest.TempPathFactory, value: Any
) -> None:
    path = tmp_path_factory.mktemp("state") / "mission.json"
    _check_start(path, json.dumps(value).encode())  # Infinity/NaN included, as json writes them


@settings(max_examples=150, deadline=None)
@given(raw=st.binary(max_size=600))
def test_any_bytes_give_a_mission_or_none(
    tmp_path_factory: pytest.TempPathFactory, raw: bytes
) -> None:
    _check_start(tmp_path_factory.mktemp("state") / "mission.json", raw)


ITEM = st.builds(
    MissionItem, seq=st.just(0), frame=st.sampled_from([3, 6]),
    command=st.sampled_from([NAV_WAYPOINT, NAV_LOITER_TIME, NAV_LAND, NAV_RTL]),
    current=st.integers(0, 255), autocontinue=st.integers(0, 255),
    params=st.tuples(st.floats(0, 3600), st.floats(0, 1000), st.floats(width=32),
                     st.floats(width=32) | st.just(math.nan)),
    x=st.integers(HOME[0] - 50_000, HOME[0] + 50_000),
    y=st.integers(HOME[1] - 50_000, HOME[1] + 50_000), z=st.floats(0, 100, width=32),
)  # fmt: skip


def _same(a: MissionItem, b: MissionItem) -> bool:
    """Equal, a NaN parameter ("unchanged") matching a NaN or an infinity (stored as null)."""

    def p(it: MissionItem) -> tuple[object, ...]:
        return tuple(v if math.isfinite(v) else None for v in it.params)

    return (a.seq, a.frame, a.command, a.current, a.autocontinue, a.x, a.y, a.z, p(a)) == (
        b.seq, b.frame, b.command, b.current, b.autocontinue, b.x, b.y, b.z, p(b))  # fmt: skip


@settings(max_examples=100, deadline=None)
@given(rows=st.lists(ITEM, min_size=1, max_size=6), data=st.data())
def test_a_saved_mission_comes_back_as_it_was(
    tmp_path_factory: pytest.TempPathFactory, rows: list[MissionItem], data: st.DataObject
) -> None:
    """Anything the upload checks accept (NaN yaw, float32 extremes in param3/4) survives
    a restart: same items, same current (an infinite param3/4 comes back NaN)."""
    items = [MissionItem(i, *list(vars(it).values())[1:]) for i, it in enumerate(rows)]
    if validate(items, HOME, LIMITS)[0] != ACCEPTED:
        return
    path = tmp_path_factory.mktemp("state") / "mission.json"
    first = MissionServer(HOME, lambda: LIMITS, path)
    current = data.draw(st.integers(0, len(items) - 1))
    first._replace(items, current)
    again = MissionServer(HOME, lambda: LIMITS, path)
    assert again.notes == [f"mission of {len(items)} items restored"]
    assert again.current == current and all(map(_same, again.items, items))


@pytest.mark.parametrize("reason, row", [
    ("frame is not an integer", {"frame": "6"}),
    ("x is not an integer", {"x": 2**40}),
    ("seq", {"seq": 3}),
    ("a param is not a finite", {"params": [0, 1e39, 0, 0]}),
    ("z is not", {"z": True}),
])  # fmt: skip
def test_a_bad_field_refuses_the_whole_file_with_its_reason(
    tmp_path: Path, reason: str, row: dict[str, Any]
) -> None:
    good = {"seq": 0, "frame": 6, "command": NAV_WAYPOINT, "current": 1, "autocontinue": 1,
            "params": [0, 2, 0, None], "x": HOME[0], "y": HOME[1], "z": 10.0}  # fmt: skip
    assert mission_from_json({"current": 0, "items": [good]})[0][0].z == 10.0
    path = tmp_path / "mission.json"
    bad = {"current": 0, "items": [good, dict(good, seq=1, **row) if "seq" not in row else
                                   dict(good, **row)]}  # fmt: skip
    server = _check_start(path, json.dumps(bad).encode())
    assert server.items == [] and reason in server.notes[0], server.notes


# -- autopilot serve on a hostile state directory (the autopilot alone, free ports) --------
HOSTILE = {
    "nested 100 000 deep": "[" * 100_000 + "]" * 100_000,
    "current Infinity": '{"current": Infinity, "items": []}',
    "a field of the wrong type": json.dumps({"current": 0, "items": [{
        "seq": 0, "frame": "6", "command": 16, "current": 1, "autocontinue": 1,
        "params": [0, 2, 0, 0], "x": HOME[0], "y": HOME[1], "z": 10.0}]}),
}  # fmt: skip


@pytest.mark.parametrize("case", list(HOSTILE))
def test_autopilot_serve_starts_with_no_mission_and_one_line(
    tmp_path: Path, case: str, udp_port: int, free_udp_port: Any
) -> None:
    state = tmp_path / "state"
    state.mkdir()
    (state / "mission.json").write_text(HOSTILE[case])
    cmd = [sys.executable, "-m", "autopilot.cli", "serve", "--fly", "none",
           "--sim", f"udpout:127.0.0.1:{free_udp_port()}",
           "--gcs", f"udpout:127.0.0.1:{udp_port}", "--state-dir", str(state)]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    conn = None
    try:
        conn = connect(f"udpin:127.0.0.1:{udp_port}", 120.0)
        assert download_mission(conn, 10.0) == []  # started, with no mission
        items = make_mission("T4").items
        upload_mission(conn, items, 10.0)  # and takes a new one, which is kept
        for _ in range(50):
            if (state / "mission.json").exists():
                break
            time.sleep(0.1)
        stored = json.loads((state / "mission.json").read_text())
        assert len(stored["items"]) == len(items)
    finally:
        if conn is not None:
            conn.close()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, out + err
    assert "Traceback" not in out + err
    lines = [line for line in out.splitlines() if "mission.json" in line]
    assert len(lines) == 1 and "ignored" in lines[0] and "kept as mission.json.corrupt" in lines[0]
    assert (state / "mission.json.corrupt").read_text() == HOSTILE[case]
