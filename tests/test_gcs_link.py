"""The GCS link against a real client (pymavlink) over UDP on 127.0.0.1.

One SITL flies the printed T1 (it switches at t = 5 s) at 4x real time; a
pymavlink ground station listens on an ephemeral port the autopilot sends to.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Iterator
from typing import Any

import pytest
from pymavlink import mavutil

from gcs.sitl import Sitl, SitlConfig

M = mavutil.mavlink


@pytest.fixture(scope="module")
def link() -> Iterator[tuple[Any, Sitl]]:
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    port = gcs.port.getsockname()[1]
    cfg = SitlConfig(fly="T1", speed="4", gcs=[f"udpout:127.0.0.1:{port}"], duration_s=600.0)
    with Sitl(cfg) as sitl:
        hb = gcs.wait_heartbeat(timeout=30)
        assert hb is not None, sitl.text("autopilot")
        yield gcs, sitl
    gcs.close()


def _recv(gcs: Any, kind: str | list[str], timeout: float = 10.0, cond: Any = None) -> Any:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = gcs.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None and (cond is None or cond(m)):
            return m
    return None


def _command(gcs: Any, cmd: int, *params: float) -> Any:
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(1, 1, cmd, 0, *p)
    return _recv(gcs, "COMMAND_ACK", cond=lambda m: m.command == cmd)


def test_heartbeat_identity(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    hb = _recv(gcs, "HEARTBEAT")
    assert hb.get_srcComponent() == 1 and hb.get_srcSystem() == 1
    assert hb.type == M.MAV_TYPE_QUADROTOR and hb.autopilot == M.MAV_AUTOPILOT_PX4
    assert hb.base_mode & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert (hb.custom_mode >> 16) & 0xFF == 4  # PX4 AUTO


def test_autopilot_version_on_request(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    ack = _command(gcs, M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    assert ack.target_system == 255 and ack.target_component == 190
    ver = _recv(gcs, "AUTOPILOT_VERSION")
    for bit in ("MISSION_INT", "COMMAND_INT", "PARAM_ENCODE_BYTEWISE", "MAVLINK2"):
        assert ver.capabilities & getattr(M, f"MAV_PROTOCOL_CAPABILITY_{bit}"), bit
    assert ver.flight_sw_version >> 24 == 0 and ver.flight_sw_version & 0xFF == 255


def test_unknown_command_is_unsupported(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    ack = _command(gcs, M.MAV_CMD_DO_SET_SERVO, 1, 1500)
    assert ack is not None and ack.result == M.MAV_RESULT_UNSUPPORTED


def test_change_speed_command(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    for bad in (float("nan"), 500.0, 0.0):
        ack = _command(gcs, M.MAV_CMD_DO_CHANGE_SPEED, 1, bad, -1)
        assert ack is not None and ack.result == M.MAV_RESULT_DENIED, bad
    ack = _command(gcs, M.MAV_CMD_DO_CHANGE_SPEED, 1, -1, -1)  # -1: no change
    assert ack is not None and ack.result == M.MAV_RESULT_ACCEPTED
    gcs.mav.command_long_send(1, 1, M.MAV_CMD_DO_CHANGE_SPEED, 0, 1, 4.0, -1, 0, 0, 0, 0)
    ack = said = None
    end = time.monotonic() + 10
    while time.monotonic() < end and (ack is None or said is None):
        m = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5)
        if m is not None and m.get_type() == "COMMAND_ACK":
            ack = m if m.command == M.MAV_CMD_DO_CHANGE_SPEED else ack
        elif m is not None and m.text.startswith("speed 4 m/s"):
            said = m  # carried out, or refused with the reason
    # T1 is a named reference: no speed to change, and the ACK says so
    assert said is not None and "refused" in said.text
    assert ack is not None and ack.result == M.MAV_RESULT_DENIED


def _param_list(gcs: Any) -> dict[int, Any]:
    gcs.mav.param_request_list_send(1, 1)
    got: dict[int, Any] = {}
    count = None
    end = time.monotonic() + 15
    while time.monotonic() < end and (count is None or len(got) < count):
        m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
        if m is not None:
            count = m.param_count
            assert m.param_index not in got or got[m.param_index].param_id == m.param_id
            got[m.param_index] = m
    return got


def test_parameter_list_complete(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    got = _param_list(gcs)
    count = next(iter(got.values())).param_count
    assert sorted(got) == list(range(count))
    names = {m.param_id for m in got.values()}
    assert {
        "SW_P_TH",
        "SW_HYST",
        "SW_PSI_MED",
        "SW_PSI_HIGH",
        "SW_LAMBDA",
        "SW_NW",
        "MIS_TAKEOFF_ALT",
        "SYS_AUTOSTART",
        "SYS_PRESET",
    } <= names
    assert all(len(n) <= 16 for n in names)
    p_th = next(m for m in got.values() if m.param_id == "SW_P_TH")
    assert p_th.param_type == M.MAV_PARAM_TYPE_REAL32 and p_th.param_value == pytest.approx(0.65)
    nw = next(m for m in got.values() if m.param_id == "SW_NW")
    assert nw.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", nw.param_value))[0] == 20  # bytewise


def _set(gcs: Any, name: str, value: float, ptype: int = M.MAV_PARAM_TYPE_REAL32) -> Any:
    gcs.mav.param_set_send(1, 1, name.encode(), value, ptype)
    return _recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == name)


def test_param_set_validates(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    ok = _set(gcs, "SW_REARM", 2.0)
    assert ok.param_value == pytest.approx(2.0)
    refused = _set(gcs, "SW_P_TH", 99.0)  # range [0, 5]
    assert refused.param_value == pytest.approx(0.65)
    assert _recv(gcs, "STATUSTEXT", cond=lambda m: "refused" in m.text) is not None
    raw = struct.unpack("<f", struct.pack("<i", 25))[0]
    nw = _set(gcs, "SW_NW", raw, M.MAV_PARAM_TYPE_INT32)
    assert struct.unpack("<i", struct.pack("<f", nw.param_value))[0] == 25
    gcs.mav.param_request_read_send(1, 1, b"SW_NW", -1)
    back = _recv(gcs, "PARAM_VALUE", cond=lambda m: m.param_id == "SW_NW")
    assert struct.unpack("<i", struct.pack("<f", back.param_value))[0] == 25


def _period_ms(gcs: Any, kind: str, n: int = 6) -> float:
    stamps = []
    end = time.monotonic() + 20
    while len(stamps) < n and time.monotonic() < end:
        m = gcs.recv_match(type=kind, blocking=True, timeout=0.5)
        if m is not None:
            stamps.append(m.time_boot_ms)
    assert len(stamps) == n, f"only {len(stamps)} {kind}"
    return (stamps[-1] - stamps[0]) / (n - 1)


def test_message_interval_change_takes_effect(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    assert _period_ms(gcs, "GLOBAL_POSITION_INT") == pytest.approx(200, abs=15)  # 5 Hz default
    ack = _command(gcs, M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 50000)
    assert ack.result == M.MAV_RESULT_ACCEPTED
    time.sleep(0.3)
    gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=False)
    assert _period_ms(gcs, "GLOBAL_POSITION_INT", 10) == pytest.approx(50, abs=10)  # 20 Hz


def test_switch_events_arrive_as_statustext_and_named_values(link: tuple[Any, Sitl]) -> None:
    gcs, sitl = link
    assert sitl.wait_for("autopilot", " switch ", timeout_s=60), sitl.text("autopilot")
    names = set()
    end = time.monotonic() + 10
    while time.monotonic() < end and len(names) < 4:
        m = gcs.recv_match(type="NAMED_VALUE_FLOAT", blocking=True, timeout=0.5)
        if m is not None:
            names.add(m.name)
            assert math.isfinite(m.value)
    assert names == {"P", "Psi", "law", "tier"}


def test_timesync_and_ping(link: tuple[Any, Sitl]) -> None:
    gcs, _ = link
    ts = None
    for _ in range(5):  # as clients do, ask again if a request or its answer is lost
        gcs.mav.timesync_send(0, 123456789)
        ts = _recv(gcs, "TIMESYNC", timeout=2.0, cond=lambda m: m.ts1 == 123456789)
        if ts is not None:
            break
    assert ts is not None and ts.tc1 > 0


@pytest.mark.parametrize("length", [30, 120, 100])
def test_long_statustext_goes_in_chunks(udp_port: int, length: int) -> None:
    from autopilot.node import AutopilotNode, AutopilotOptions
    from autopilot.serve import Ports
    from autopilot.supervisor import Variant
    from mavcontract.presets import get_preset

    text = "".join(chr(ord("a") + i % 26) for i in range(length))
    station = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}")
    opts = AutopilotOptions(get_preset("paper"), Variant.DUAL, None,
                            gcs=[f"udpout:127.0.0.1:{udp_port}"])  # fmt: skip
    node = AutopilotNode(opts, echo=lambda _text: None)
    link = Ports(None, opts.gcs)
    try:
        link.send(node.gcs.say(text))
        link.flush()  # streamed text waits in the outbox for company (the loop flushes it)
        chunks = []
        while True:
            m = station.recv_match(type="STATUSTEXT", blocking=True, timeout=2.0)
            assert m is not None, chunks
            chunks.append(m)
            if len(m.text) < 50:  # a chunk shorter than 50 ends the message
                break
    finally:
        link.close()
        station.close()
    assert "".join(c.text for c in chunks) == text
    assert [c.chunk_seq for c in chunks] == list(range(len(chunks)))
    assert len({c.id for c in chunks}) == 1 and (chunks[0].id == 0) == (length <= 50)
    assert len(chunks) == (1 if length <= 50 else length // 50 + 1)
