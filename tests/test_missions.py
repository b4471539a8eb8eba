"""Mission protocol against pymavlink ground stations over UDP on 127.0.0.1."""

from __future__ import annotations

import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink import mavutil

from gcs.sitl import Sitl, SitlConfig

M = mavutil.mavlink
HOME = (47.397742, 8.545594)


@pytest.fixture(scope="module")
def gcs() -> Iterator[tuple[Any, Sitl]]:
    conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = conn.port.getsockname()[1]
    cfg = SitlConfig(fly="T2", speed="1", gcs=[f"udpout:127.0.0.1:{port}"], duration_s=600.0)
    with Sitl(cfg) as sitl:
        assert conn.wait_heartbeat(timeout=30) is not None, sitl.text("autopilot")
        yield conn, sitl
    conn.close()


def _items(n: int, command_at: dict[int, int] | None = None, frame: int = 6) -> list[Any]:
    out = []
    for seq in range(n):
        cmd = M.MAV_CMD_NAV_TAKEOFF if seq == 0 else M.MAV_CMD_NAV_WAYPOINT
        cmd = (command_at or {}).get(seq, cmd)
        lat = int((HOME[0] + 1e-5 * seq) * 1e7)
        lon = int((HOME[1] + 2e-5 * seq) * 1e7)
        out.append(M.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 1 if seq == 0 else 0, 1, 0.0, 0.5, 0.0, float("nan"),
            lat, lon, 5.0 + seq * 0.1, 0))  # fmt: skip
    return out


def _wait(conn: Any, kind: str | list[str], timeout: float = 5.0) -> Any:
    return conn.recv_match(type=kind, blocking=True, timeout=timeout)


def _upload(
    conn: Any,
    items: list[Any],
    skip_first_request_of: int | None = None,
    never_answer: int | None = None,
) -> int:
    """Upload as a GCS does; ``skip_first_request_of``: one request for that item
    is lost; ``never_answer``: that item is never sent (the vehicle must give up)."""
    conn.mav.mission_count_send(1, 1, len(items), 0)
    skipped = False
    end = time.monotonic() + 20
    while time.monotonic() < end:
        m = _wait(conn, ["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"])
        if m is None:
            continue
        if m.get_type() == "MISSION_ACK":
            return int(m.type)
        if m.seq == skip_first_request_of and not skipped:
            skipped = True  # as if this request were lost
            continue
        if m.seq != never_answer:
            conn.mav.send(items[m.seq])
    raise TimeoutError("no MISSION_ACK")


def _download(conn: Any) -> list[Any]:
    conn.mav.mission_request_list_send(1, 1, 0)
    count = _wait(conn, "MISSION_COUNT").count
    got = []
    for seq in range(count):
        conn.mav.mission_request_int_send(1, 1, seq, 0)
        got.append(_wait(conn, "MISSION_ITEM_INT"))
    conn.mav.mission_ack_send(1, 1, 0, 0)
    return got


def _same(a: list[Any], b: list[Any]) -> bool:
    keys = ("seq", "frame", "command", "x", "y", "autocontinue")
    return len(a) == len(b) and all(
        all(getattr(x, k) == getattr(y, k) for k in keys) and abs(x.z - y.z) < 1e-4
        for x, y in zip(a, b, strict=True)
    )


def test_upload_download_round_trip(gcs: tuple[Any, Sitl]) -> None:
    conn, _ = gcs
    items = _items(25)
    assert _upload(conn, items) == M.MAV_MISSION_ACCEPTED
    assert _same(_download(conn), items)
    cur = _wait(conn, "MISSION_CURRENT")
    assert cur.total == 25


def test_lost_request_is_sent_again(gcs: tuple[Any, Sitl]) -> None:
    conn, _ = gcs
    items = _items(8)
    assert _upload(conn, items, skip_first_request_of=3) == M.MAV_MISSION_ACCEPTED
    assert _same(_download(conn), items)


def test_unsupported_item_rejected_old_mission_intact(gcs: tuple[Any, Sitl]) -> None:
    conn, _ = gcs
    good = _items(6)
    assert _upload(conn, good) == M.MAV_MISSION_ACCEPTED
    bad = _items(6, command_at={4: M.MAV_CMD_DO_SET_SERVO})
    assert _upload(conn, bad) == M.MAV_MISSION_UNSUPPORTED
    assert _same(_download(conn), good)
    bad_frame = _items(6, frame=M.MAV_FRAME_BODY_FRD)
    assert _upload(conn, bad_frame) == M.MAV_MISSION_UNSUPPORTED_FRAME
    assert _same(_download(conn), good)


def test_count_zero_clears(gcs: tuple[Any, Sitl]) -> None:
    conn, _ = gcs
    assert _upload(conn, _items(3)) == M.MAV_MISSION_ACCEPTED
    conn.mav.mission_count_send(1, 1, 0, 0)
    assert _wait(conn, "MISSION_ACK").type == M.MAV_MISSION_ACCEPTED
    assert _download(conn) == []


def test_second_uploader_denied_and_stalled_upload_cancelled(gcs: tuple[Any, Sitl]) -> None:
    conn, _ = gcs
    good = _items(4)
    assert _upload(conn, good) == M.MAV_MISSION_ACCEPTED
    conn.mav.mission_count_send(1, 1, 5, 0)  # then never answers its requests
    assert _wait(conn, "MISSION_REQUEST_INT") is not None
    ap_addr = next(iter(conn.clients))  # the autopilot, as our udpin socket learnt it
    other = mavutil.mavlink_connection(f"udpout:{ap_addr[0]}:{ap_addr[1]}", source_system=254,
                                       source_component=190)  # fmt: skip
    try:
        other.mav.mission_count_send(1, 1, 3, 0)
        ack = other.recv_match(type="MISSION_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.type == M.MAV_MISSION_DENIED
    finally:
        other.close()
    ack = None
    end = time.monotonic() + 10  # 5 re-requests at 0.25 s, then the vehicle gives up
    while time.monotonic() < end and ack is None:
        ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=0.5)
    assert ack is not None and ack.type == M.MAV_MISSION_OPERATION_CANCELLED
    assert _same(_download(conn), good)


@pytest.mark.parametrize("k", [0, 3, 6])
def test_failed_upload_at_item_k_leaves_the_old_mission(gcs: tuple[Any, Sitl], k: int) -> None:
    conn, _ = gcs
    good = _items(5)
    assert _upload(conn, good) == M.MAV_MISSION_ACCEPTED
    before = _download(conn)
    assert _same(before, good)
    bad = _items(7, command_at={k: M.MAV_CMD_DO_SET_SERVO})  # rejected at item k
    assert _upload(conn, bad) == M.MAV_MISSION_UNSUPPORTED
    assert _same(_download(conn), before)
    assert _upload(conn, _items(7), never_answer=k) == M.MAV_MISSION_OPERATION_CANCELLED
    assert _same(_download(conn), before)
    below = _items(7)
    below[k] = M.MAVLink_mission_item_int_message(
        1, 1, k, 6, below[k].command, 0, 1, 0.0, 0.5, 0.0, 0.0, below[k].x, below[k].y, -3.0, 0
    )
    assert _upload(conn, below) == M.MAV_MISSION_INVALID_PARAM7  # below home
    assert _same(_download(conn), before)


def _param_set(conn: Any, name: str, value: float) -> None:
    conn.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
    end = time.monotonic() + 10
    while time.monotonic() < end:
        m = _wait(conn, "PARAM_VALUE")
        if m is not None and m.param_id == name:
            assert abs(m.param_value - value) < 1e-6, f"{name} not set"
            return
    raise TimeoutError(f"no PARAM_VALUE for {name}")


def _refusal(conn: Any, items: list[Any]) -> tuple[int, str]:
    """Upload ``items``; the MISSION_ACK code and the STATUSTEXT that says why."""
    while _wait(conn, "STATUSTEXT", timeout=0.2) is not None:
        pass  # older text
    code = _upload(conn, items)
    end = time.monotonic() + 5
    while time.monotonic() < end:
        m = _wait(conn, "STATUSTEXT", timeout=1.0)
        if m is not None and m.text.startswith("item"):
            return code, m.text
    return code, ""


def test_far_or_high_waypoint_refused_whatever_the_distance_checks_say(
    gcs: tuple[Any, Sitl],
) -> None:
    conn, _ = gcs
    good = _items(3)
    assert _upload(conn, good) == M.MAV_MISSION_ACCEPTED
    try:
        _param_set(conn, "MIS_DIST_1WP", 0.0)  # the distance checks off, as in the issue
        _param_set(conn, "MIS_DIST_WPS", 0.0)
        far = _items(3)
        far[2].x, far[2].y = 900_000_000, 1_800_000_000  # lat 90, lon 180
        code, text = _refusal(conn, far)
        assert code == M.MAV_MISSION_INVALID_PARAM5_X and "GF_MAX_HOR_DIST" in text, text
        high = _items(3)
        high[1].z = 500.0  # above GF_MAX_VER_DIST (120 m)
        code, text = _refusal(conn, high)
        assert code == M.MAV_MISSION_INVALID_PARAM7 and "GF_MAX_VER_DIST" in text, text
        _param_set(conn, "GF_MAX_HOR_DIST", 0.0)  # the fence off too: the hard limit holds
        code, text = _refusal(conn, far)
        assert code == M.MAV_MISSION_INVALID_PARAM5_X and "hard limit" in text, text
        assert _same(_download(conn), good)  # every refusal kept the old mission
    finally:
        for name, value in (("MIS_DIST_1WP", 900.0), ("MIS_DIST_WPS", 900.0),
                            ("GF_MAX_HOR_DIST", 1000.0)):  # fmt: skip
            _param_set(conn, name, value)
