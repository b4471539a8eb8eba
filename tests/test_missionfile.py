"""Mission file readers under hostile input: arbitrary bytes and JSON values (Hypothesis),
and the gcs commands that read them (one line, exit 2, before anything starts)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from json_values import any_json
from pymavlink.dialects.v20 import common as mavlink

from gcs.link import _to_msg
from gcs.missionfile import POSITION_COMMANDS, MissionFile, MissionFileError, read

GCS = [sys.executable, "-m", "gcs.cli"]
ROOT = Path(__file__).resolve().parents[1]
_MAV = mavlink.MAVLink(None)


def _valid(m: MissionFile) -> None:
    """What a reader may return: items that go on the wire, positions on Earth."""
    for seq, it in enumerate(m.items):
        _to_msg(seq, it).pack(_MAV)  # every field fits MISSION_ITEM_INT
        if it.command in POSITION_COMMANDS and it.frame != 2:
            assert -90.0 <= it.lat <= 90.0 and -180.0 <= it.lon <= 180.0
            assert math.isfinite(it.alt)
    if m.home is not None:
        assert -90.0 <= m.home[0] <= 90.0 and -180.0 <= m.home[1] <= 180.0


def _read_bytes(data: bytes, suffix: str) -> None:
    fd, name = tempfile.mkstemp(suffix=suffix)
    try:
        os.write(fd, data)
        os.close(fd)
        try:
            m = read(Path(name))
        except MissionFileError as exc:
            assert name in str(exc)  # the message names the file
            return
        _valid(m)
    finally:
        os.unlink(name)


SUFFIXES = st.sampled_from([".plan", ".waypoints", ".txt"])
FIELD = st.one_of(
    st.sampled_from(["0", "1", "3", "16", "22", "nan", "inf", "-inf", "1e400", "-1", "2.5",
                     "47.39", "8.54", "91", "1e30", "x", "0x10", "1_0"]),
    st.text(max_size=6),
)  # fmt: skip
WPL_LINE = st.lists(FIELD, min_size=0, max_size=14).map("\t".join)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.binary(max_size=600), SUFFIXES)
def test_arbitrary_bytes_give_a_mission_or_a_mission_file_error(data: bytes, suffix: str) -> None:
    _read_bytes(data, suffix)


@settings(max_examples=300, deadline=None)
@given(st.lists(WPL_LINE, max_size=6))
def test_wpl_lines_of_arbitrary_fields(lines: list[str]) -> None:
    _read_bytes(("QGC WPL 110\n" + "\n".join(lines)).encode(), ".waypoints")


JSON = any_json(text=8, items=8, entries=6, leaves=40)
NUMBERISH = (
    st.none() | st.booleans() | st.integers(-(2**70), 2**70) | st.floats() | st.text(max_size=3)
)
ITEM = st.fixed_dictionaries(
    {"type": st.sampled_from(["SimpleItem", "ComplexItem"]) | JSON},
    optional={
        "command": NUMBERISH, "frame": NUMBERISH, "autoContinue": NUMBERISH,
        "params": st.lists(NUMBERISH, min_size=6, max_size=8) | JSON,
    },
)  # fmt: skip


@settings(max_examples=400, deadline=None)
@given(JSON)
def test_arbitrary_json_values_as_a_plan(value: object) -> None:
    _read_bytes(json.dumps(value).encode(), ".plan")


@settings(max_examples=400, deadline=None)
@given(st.lists(ITEM | JSON, max_size=4) | JSON, JSON | st.lists(NUMBERISH, max_size=4))
def test_plans_with_arbitrary_items_and_home(items: object, home: object) -> None:
    plan = {"fileType": "Plan", "mission": {"items": items, "plannedHomePosition": home}}
    _read_bytes(json.dumps(plan).encode(), ".plan")


def test_deeply_nested_json_is_a_mission_file_error(tmp_path: Path) -> None:
    path = tmp_path / "deep.plan"
    path.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(MissionFileError, match="deep.plan"):
        read(path)


# -- the commands: one line naming the file, exit 2, nothing started -------------------------


def _bad_files(tmp: Path) -> dict[str, Path]:
    noise = bytes(range(256)) * 4  # not UTF-8 from its second byte on
    files = {
        "random .plan": (tmp / "noise.plan", noise),
        "random .waypoints": (tmp / "noise.waypoints", noise),
        "items is a string": (tmp / "x.plan",
                              json.dumps({"fileType": "Plan", "mission": {"items": "x"}}).encode()),
        "NaN frame in a WPL line": (tmp / "nan.waypoints",
                                    b"QGC WPL 110\n0\t0\tnan\t16\t0\t0\t0\t0\t47.4\t8.5\t5\t1\n"),
        "header only": (tmp / "empty.waypoints", b"QGC WPL 110\n"),
    }  # fmt: skip
    for path, data in files.values():
        path.write_bytes(data)
    return {k: p for k, (p, _) in files.items()}


UPLOAD = ["mission", "upload", "--connect", "udpin:127.0.0.1:9"]


@pytest.mark.parametrize("command", [["fly"], ["mission", "show"], UPLOAD])
def test_bad_mission_files_are_one_line_and_exit_2(tmp_path: Path, command: list[str]) -> None:
    for what, path in _bad_files(tmp_path).items():
        if what == "header only" and command[-1] == "show":
            continue  # an empty mission is shown as empty
        out = subprocess.run([*GCS, *command[:2], str(path), *command[2:]], capture_output=True,
                             text=True, timeout=60, cwd=tmp_path)  # fmt: skip
        assert out.returncode == 2, f"{what}: {out.returncode} {out.stderr}"
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and str(path) in lines[0], f"{what}: {out.stderr}"
        assert "Traceback" not in out.stderr and "SITL up" not in out.stdout, what
    # gcs fly checked the file before starting a SITL: no log was even begun
    assert not (tmp_path / "logs").exists()


def test_header_only_wpl_is_refused_before_anything_starts(tmp_path: Path) -> None:
    path = _bad_files(tmp_path)["header only"]
    out = subprocess.run([*GCS, "fly", str(path)], capture_output=True, text=True, timeout=60,
                         cwd=tmp_path)  # fmt: skip
    assert out.returncode == 2 and "no waypoint" in out.stderr, out.stderr
    assert out.stdout == ""  # no "SITL up", no mission uploaded


@pytest.mark.parametrize("argv", [["sim.cli", "run", "T2", "--seed", "-1"],
                                  ["gcs.cli", "fly", "T2", "--seed", "-1"]])  # fmt: skip
def test_a_negative_seed_is_a_usage_error(argv: list[str]) -> None:
    out = subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)  # fmt: skip
    assert out.returncode == 2 and "--seed" in out.stderr and "Traceback" not in out.stderr
