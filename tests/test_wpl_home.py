"""The planned home of a WPL file (QGroundControl's rule: line 0 of a ``QGC WPL 110`` file)
and the move of a mission to another home (``gcs fly --home``), under Hypothesis."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import pymap3d
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.flight.mission import MissionItem
from autopilot.flight.planned_home import without_planned_home
from gcs.missionfile import (
    DO_CHANGE_SPEED,
    FileItem,
    MissionFile,
    MissionFileError,
    make_mission,
    read,
    write,
)
from gcs.relocate import reference_point, relocate
from mavcontract.presets import Home

LAT = st.floats(-80.0, 80.0)
LON = st.floats(-179.0, 179.0)
ALT = st.floats(-400.0, 5000.0)
HOMES = st.tuples(LAT, LON, ALT).filter(lambda h: abs(h[0]) > 1e-3 or abs(h[1]) > 1e-3)
OFFSET = st.floats(-3000.0, 3000.0)  # metres north / east of the planned home
COMMANDS = st.sampled_from([16, 19, 21, 22, DO_CHANGE_SPEED])
FRAMES = st.sampled_from([0, 3, 6])


@st.composite
def missions(draw: st.DrawFn) -> MissionFile:
    """A mission of position and speed items planned about a random home."""
    home = draw(HOMES)
    items = []
    for _ in range(draw(st.integers(1, 8))):
        command = draw(COMMANDS)
        if command == DO_CHANGE_SPEED:
            items.append(FileItem(2, command, (1.0, draw(st.floats(0.5, 20.0)), -1.0, 0.0),
                                  0.0, 0.0, 0.0))  # fmt: skip
            continue
        lat, lon, _ = pymap3d.ned2geodetic(draw(OFFSET), draw(OFFSET), 0.0, *home)
        items.append(FileItem(draw(FRAMES), command, (0.0, 0.0, 0.0, 0.0), float(lat),
                              float(lon), draw(st.floats(0.0, 120.0))))  # fmt: skip
    return MissionFile(items, home)


def _roundtrip(m: MissionFile) -> MissionFile:
    fd, name = tempfile.mkstemp(suffix=".waypoints")
    os.close(fd)
    try:
        write(Path(name), m)
        return read(Path(name))
    finally:
        os.unlink(name)


@settings(max_examples=60, deadline=None)
@given(missions())
def test_written_home_line_reads_back_as_home_and_is_not_flown(m: MissionFile) -> None:
    back = _roundtrip(m)
    assert back.home == pytest.approx(m.home, abs=1e-6)
    assert len(back.items) == len(m.items)
    for a, b in zip(m.items, back.items, strict=True):
        assert (a.command, a.frame) == (b.command, b.frame)
        assert (a.lat, a.lon, a.alt) == pytest.approx((b.lat, b.lon, b.alt), abs=1e-6)


def test_home_line_is_written_as_mission_planner_writes_it(tmp_path: Path) -> None:
    path = tmp_path / "t2.waypoints"
    write(path, make_mission("T2"))
    lines = path.read_text().splitlines()
    fields = lines[1].split("\t")
    assert lines[0] == "QGC WPL 110"
    assert fields[:4] == ["0", "1", "0", "16"] and fields[11] == "1"
    home = Home()
    assert [float(f) for f in fields[8:11]] == pytest.approx([home.lat_deg, home.lon_deg,
                                                              home.alt_m])  # fmt: skip
    assert lines[2].split("\t")[:4] == ["1", "0", "3", "22"]  # the takeoff at seq 1


def _wpl(header: str, rows: list[tuple[float, ...]]) -> str:
    out = [header]
    for seq, (current, frame, command, lat, lon, alt) in enumerate(rows):
        out.append(f"{seq}\t{current:g}\t{frame:g}\t{command:g}\t0\t0\t0\t0\t{lat!r}\t{lon!r}\t"
                   f"{alt!r}\t1")  # fmt: skip
    return "\n".join(out) + "\n"


LINE0 = st.tuples(st.sampled_from([0, 1]), st.sampled_from([0, 3, 6]),
                  st.sampled_from([0, 16, 21, 22, 178]), LAT, LON, ALT)  # fmt: skip


@settings(max_examples=80, deadline=None)
@given(st.sampled_from(["QGC WPL 110", "QGC WPL 120"]), LINE0,
       st.lists(st.tuples(st.just(0), st.just(3), st.just(16), LAT, LON, st.floats(1, 50)),
                max_size=4))  # fmt: skip
def test_line_zero_is_home_by_qgc_rule(header: str, line0: tuple, rest: list[tuple]) -> None:
    """110: line 0 is home unless a command no home line has (our older files' takeoff);
    120: never. What is not home is flown."""
    fd, name = tempfile.mkstemp(suffix=".waypoints")
    try:
        os.write(fd, _wpl(header, [line0, *rest]).encode())
        os.close(fd)
        m = read(Path(name))
    finally:
        os.unlink(name)
    is_home = header == "QGC WPL 110" and line0[2] in (0, 16)
    assert len(m.items) == len(rest) + (0 if is_home else 1)
    unset = line0[3] == 0.0 and line0[4] == 0.0
    if is_home and not unset:
        assert m.home == pytest.approx(line0[3:])
    else:
        assert m.home is None
    if not is_home:
        assert m.items[0].command == line0[2]


def test_our_older_files_keep_their_takeoff(tmp_path: Path) -> None:
    path = tmp_path / "old.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t3\t22\t0\t0\t0\t0\t47.3978\t8.5456\t5\t1\n"
                    "1\t0\t3\t21\t0\t0\t0\t0\t47.3978\t8.5456\t0\t1\n")  # fmt: skip
    m = read(path)
    assert m.home is None and [it.command for it in m.items] == [22, 21]
    assert "QGroundControl would take it as home" in m.notes[0]


def test_a_header_only_home_is_no_mission(tmp_path: Path) -> None:
    path = tmp_path / "home-only.waypoints"
    path.write_text("QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t47.3978\t8.5456\t488\t1\n")
    m = read(path)
    assert m.items == [] and m.home == pytest.approx((47.3978, 8.5456, 488.0))
    from gcs.missionfile import check_flyable

    with pytest.raises(MissionFileError, match="no waypoint"):
        check_flyable(m, path)


def _ned(it: FileItem, ref: tuple[float, float, float]) -> tuple[float, float]:
    n, e, _ = pymap3d.geodetic2ned(it.lat, it.lon, ref[2], *ref)
    return float(n), float(e)


@settings(max_examples=60, deadline=None)
@given(missions(), HOMES, st.booleans())
def test_relocate_keeps_offsets_and_relative_altitudes(
    m: MissionFile, new_home: tuple[float, float, float], planned: bool
) -> None:
    if not planned:  # a file with no home: moved about its first position item
        m = MissionFile(m.items, None)
    ref = reference_point(m)
    moved = relocate(m, new_home)
    assert moved.home == new_home and len(moved.items) == len(m.items)
    if ref is None:
        assert moved.items == m.items
        return
    ref_alt = ref[2] if planned else new_home[2]
    for a, b in zip(m.items, moved.items, strict=True):
        assert (a.command, a.frame, a.params) == (b.command, b.frame, b.params)
        if a.command == DO_CHANGE_SPEED:
            assert b == a
            continue
        before = _ned(a, (ref[0], ref[1], ref_alt))
        after = _ned(b, new_home)
        assert after == pytest.approx(before, abs=0.05)  # metres, 3 km out
        shift = new_home[2] - ref_alt if a.frame == 0 else 0.0
        assert math.isclose(b.alt, a.alt + shift, abs_tol=1e-6)


def _items(*rows: tuple[int, int, int]) -> list[MissionItem]:
    return [MissionItem(seq, frame, command, int(seq == 0), 1, (0.0, 0.0, 0.0, 0.0),
                        473977420, 85455940, 5.0) for seq, frame, command in rows]  # fmt: skip


def test_the_vehicle_drops_an_uploaded_planned_home() -> None:
    """MAVProxy's ``wp load`` sends line 0: item 0, NAV_WAYPOINT in MAV_FRAME_GLOBAL."""
    kept = without_planned_home(_items((0, 0, 16), (1, 3, 22), (2, 3, 21)))
    assert [(it.seq, it.command) for it in kept] == [(0, 22), (1, 21)]
    flyable = _items((0, 3, 16), (1, 3, 21))  # a relative-altitude waypoint: flown
    assert without_planned_home(flyable) == flyable
    alone = _items((0, 0, 16))  # nothing after it: left for validation to refuse
    assert without_planned_home(alone) == alone
    amsl_first = _items((0, 0, 16), (1, 0, 16), (2, 3, 21))  # an AMSL waypoint, no takeoff
    assert without_planned_home(amsl_first) == amsl_first  # flown as written
