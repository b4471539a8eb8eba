"""Hypothesis fuzzing of the autopilot's MAVLink input from ground stations.

Random bytes, truncated and bad-CRC frames, and valid frames of every message
type with random field values (NaN, inf, extremes, out-of-range enums) go to
a real GcsLink over UDP on 127.0.0.1. It must never raise, must still answer
afterwards, and any mission it accepts must be flyable. Bounded in CI:
``FUZZ_EXAMPLES`` (environment) examples per test, 100 by default.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest
from fuzz_harness import INBOUND, Harness, M, accepted_mission_is_valid
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from autopilot.node import mission_steps
from autopilot.parameters import ParameterStore
from autopilot.supervisor import Variant
from mavcontract.presets import Home, get_preset

EXAMPLES = int(os.environ.get("FUZZ_EXAMPLES", "100"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])  # fmt: skip

INT_RANGES = {
    "uint8_t": (0, 2**8 - 1), "int8_t": (-(2**7), 2**7 - 1),
    "uint16_t": (0, 2**16 - 1), "int16_t": (-(2**15), 2**15 - 1),
    "uint32_t": (0, 2**32 - 1), "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1), "int64_t": (-(2**63), 2**63 - 1),
}  # fmt: skip
ALL_TYPES = sorted(cls.msgname for cls in M.mavlink_map.values())
COMMANDS = [M.MAV_CMD_REQUEST_MESSAGE, M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
            M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAV_CMD_GET_MESSAGE_INTERVAL,
            M.MAV_CMD_DO_SET_MISSION_CURRENT, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
            M.MAV_CMD_NAV_RETURN_TO_LAUNCH, M.MAV_CMD_MISSION_START, M.MAV_CMD_DO_SET_MODE,
            M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_DO_REPOSITION]  # fmt: skip
PARAM_NAMES = [d.name for d in ParameterStore(get_preset("paper"), Variant.DUAL).defs]


def _value(ftype: str, length: int) -> st.SearchStrategy[Any]:
    if ftype == "char":
        return st.binary(max_size=max(1, length))
    if ftype == "uint8_t" and length:  # payload arrays: bytes are much faster to draw
        return st.binary(min_size=length, max_size=length).map(list)
    if ftype in ("float", "double"):
        one: st.SearchStrategy[Any] = st.floats(width=32 if ftype == "float" else 64)
    else:
        lo, hi = INT_RANGES[ftype]
        one = st.one_of(st.sampled_from([lo, hi, 0, 1]), st.integers(lo, hi))
    return st.lists(one, min_size=length, max_size=length) if length else one


@st.composite
def messages(draw: st.DrawFn) -> Any:
    """A valid MAVLink 2 message of a random type with random field values."""
    name = draw(st.one_of(st.sampled_from(INBOUND), st.sampled_from(ALL_TYPES)))  # half ours
    cls = getattr(M, f"MAVLink_{name.lower()}_message")
    values = []
    for field, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        length = cls.array_lengths[cls.ordered_fieldnames.index(field)]
        values.append(draw(_value(ftype, length)))
    msg = cls(*values)
    if "target_system" in cls.fieldnames and draw(st.booleans()):  # often addressed to us
        msg.target_system, msg.target_component = 1, 1
    if name == "PARAM_SET" and draw(st.booleans()):
        msg.param_id = draw(st.sampled_from(PARAM_NAMES)).encode()
    return msg


@pytest.fixture(scope="module")
def harness() -> Iterator[Harness]:
    h = Harness()
    yield h
    h.close()
    print(
        f"\nfuzz: {h.frames} datagrams sent to the GCS link, {h.link.missions.version} "
        f"missions accepted or cleared, {h.link.rejected} messages refused {h.link.errors}"
    )


EXPECTED_ERRORS = {"ValueError"}  # a field the parameter store refuses to decode


def _check(h: Harness) -> None:
    assert set(h.link.errors) <= EXPECTED_ERRORS, h.link.errors
    assert h.still_answers()
    problem = accepted_mission_is_valid(h.link.missions.items)
    assert problem is None, problem
    for step in mission_steps(h.link.missions.items, Home()):
        assert step.point is None or np.isfinite(step.point).all(), step
        assert math.isfinite(step.value), step


@FUZZ
@given(st.lists(st.binary(max_size=300), min_size=1, max_size=20))
def test_random_bytes(harness: Harness, datagrams: list[bytes]) -> None:
    harness.feed(datagrams)
    _check(harness)


@FUZZ
@given(st.lists(st.tuples(messages(), st.integers(0, 400), st.integers(0, 400),
                          st.integers(1, 255)), min_size=1, max_size=10))  # fmt: skip
def test_truncated_and_bad_crc_frames(
    harness: Harness, cuts: list[tuple[Any, int, int, int]]
) -> None:
    datagrams = []
    for msg, cut, where, flip in cuts:
        frame = bytearray(harness.pack(msg))
        datagrams.append(bytes(frame[: cut % len(frame)]))  # truncated
        frame[where % len(frame)] ^= flip  # one byte changed: the CRC no longer matches
        datagrams.append(bytes(frame))
    harness.feed(datagrams)
    _check(harness)


@FUZZ
@given(st.lists(messages(), min_size=1, max_size=20), st.booleans())
def test_valid_frames_with_random_fields(harness: Harness, msgs: list[Any], together: bool) -> None:
    frames = [harness.pack(m) for m in msgs]
    harness.feed([b"".join(frames)] if together else frames)  # several frames in one datagram too
    _check(harness)


PARAM = st.one_of(st.floats(width=32), st.integers(-(2**40), 2**40).map(float),
                  st.sampled_from([0.0, 1.0, -1.0, 21196.0, 65535.0, 65536.0, 1e30]))  # fmt: skip


@FUZZ
@given(st.lists(st.tuples(st.sampled_from(["COMMAND_LONG", "COMMAND_INT"]),
                          st.one_of(st.sampled_from(COMMANDS), st.integers(0, 2**16 - 1)),
                          st.lists(PARAM, min_size=7, max_size=7)),
                min_size=1, max_size=10))  # fmt: skip
def test_commands_with_random_params(
    harness: Harness, cmds: list[tuple[str, int, list[float]]]
) -> None:
    frames = []
    for kind, cmd, p in cmds:
        if kind == "COMMAND_LONG":
            msg = M.MAVLink_command_long_message(1, 1, cmd, 0, *p)
        else:
            x, y = (
                int(max(-(2**31), min(2**31 - 1, v))) if math.isfinite(v) else 0 for v in p[4:6]
            )
            msg = M.MAVLink_command_int_message(1, 1, 0, cmd, 0, 0, *p[0:4], x, y, p[6])
        frames.append(harness.pack(msg))
    harness.feed(frames)
    _check(harness)


MISSION_ITEM_FIELDS = st.fixed_dictionaries({
    "frame": st.sampled_from([0, 3, 6, 1, 255]), "command": st.sampled_from([16, 19, 20, 21, 22,
                                                                             178, 0, 400, 65535]),
    "param1": st.floats(width=32), "param2": st.floats(width=32),
    "x": st.sampled_from([473977420, 0, 900000000, 900000001, -(2**31), 2**31 - 1]),
    "y": st.sampled_from([85455940, 1800000000, 1800000001, -(2**31)]),
    "z": st.floats(width=32),
})  # fmt: skip


@FUZZ
@given(st.lists(MISSION_ITEM_FIELDS, min_size=1, max_size=8), st.integers(0, 2**16 - 1))
def test_mission_uploads_with_absurd_items(
    harness: Harness, items: list[dict[str, Any]], count_extra: int
) -> None:
    """A whole upload (count, then every item asked for), absurd values included."""
    h = harness
    count = len(items) if count_extra % 4 else count_extra  # sometimes a huge or zero count
    frames = [h.pack(M.MAVLink_mission_count_message(1, 1, count, 0))]
    for seq, f in enumerate(items):
        frames.append(h.pack(M.MAVLink_mission_item_int_message(
            1, 1, seq, f["frame"], f["command"], int(seq == 0), 1, f["param1"], f["param2"],
            0.0, 0.0, f["x"], f["y"], f["z"], 0)))  # fmt: skip
    h.feed(frames)
    _check(h)
