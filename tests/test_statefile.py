"""State files: any bytes on disk give a value or defaults with one line, never an exception."""

from __future__ import annotations

import json
from pathlib import Path

from hypothesis import given, settings
from hypothesis import strategies as st
from json_values import any_json

from autopilot.statefile import MAX_DEPTH, read_json, write_json

JSON = any_json(text=None, items=4, leaves=20, nan=False)


@settings(max_examples=150, deadline=None)
@given(raw=st.binary(max_size=2000))
def test_any_bytes_read_or_set_aside(tmp_path_factory: object, raw: bytes) -> None:
    d = Path(tmp_path_factory.mktemp("state"))  # type: ignore[attr-defined]
    path = d / "params.json"
    path.write_bytes(raw)
    got = read_json(path)
    if got.value is None and got.note is not None:  # refused: kept aside, never lost
        assert not path.exists()
        assert (d / "params.json.corrupt").read_bytes() == raw
        assert "\n" not in got.note and "params.json" in got.note


@settings(max_examples=100, deadline=None)
@given(value=JSON)
def test_what_we_write_reads_back(tmp_path_factory: object, value: object) -> None:
    path = Path(tmp_path_factory.mktemp("state")) / "mission.json"  # type: ignore[attr-defined]
    try:
        write_json(path, value)
    except ValueError:  # floats out of JSON's range (inf after rounding) are refused whole
        assert not path.exists()
        return
    got = read_json(path)
    if _depth(value) <= MAX_DEPTH:
        assert got.note is None and got.value == json.loads(json.dumps(value))


def _depth(value: object) -> int:
    if isinstance(value, dict):
        return 1 + max((_depth(v) for v in value.values()), default=0)
    if isinstance(value, list):
        return 1 + max((_depth(v) for v in value), default=0)
    return 0


def test_deep_nesting_and_infinity_are_set_aside(tmp_path: Path) -> None:
    deep = tmp_path / "params.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    got = read_json(deep)
    assert got.value is None and "nested deeper" in (got.note or "")
    assert (tmp_path / "params.json.corrupt").exists()
    inf = tmp_path / "mission.json"
    inf.write_text('{"current": Infinity, "items": []}')
    got = read_json(inf)
    assert got.value is None and "Infinity" in (got.note or "")


def test_absent_file_is_silent(tmp_path: Path) -> None:
    assert read_json(tmp_path / "none.json") == (None, None)
