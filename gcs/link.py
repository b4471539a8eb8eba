"""The ground station's side of MAVLink: connect, and the mission protocol as a client.

Connections are pymavlink's (``udpin:0.0.0.0:14550`` waits for the vehicle's
heartbeats, as QGroundControl does). Every wait has a timeout. With a signing
key, the vehicle's first heartbeat must be signed with it, then everything
sent is signed (link id from our process id, so two ``gcs`` commands at once
are two streams) and pymavlink drops what is not signed with it; without a
key, a vehicle that signs is a clear error rather than silence. An upload
answers every item request until the vehicle acks, and starts again after
``RESTART_S`` of silence (a lost count, request or ack); a download asks again.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

from gcs.missionfile import FileItem
from mavcontract.signing import SigningState, fingerprint, signature_ok

__all__ = ["ConnectionStringError", "LinkError", "connect", "download_mission", "home_position",
           "sign", "target", "upload_mission"]  # fmt: skip

M = mavutil.mavlink
RESTART_S = 1.5  # silence after which a transfer step is sent again (QGC's ack timeout)
ACK_NAMES = {value: entry.name for value, entry in M.enums["MAV_MISSION_RESULT"].items()}


class LinkError(RuntimeError):
    """The vehicle did not answer, or refused."""


class ConnectionStringError(ValueError):
    """A ``--connect`` string pymavlink cannot read (a usage error: exit 2)."""


def connect(
    url: str, timeout_s: float, on_wait: Callable[[], None] | None = None,
    key: bytes | None = None, key_hint: str = "--signing-key FILE",
) -> Any:  # fmt: skip
    """A pymavlink connection that has heard the autopilot's heartbeat within
    ``timeout_s``; ``on_wait()`` is called once if none came in the first 5 s.
    With ``key`` (MAVLink 2 signing) the heartbeat must be signed with it, and the
    connection signs what it sends; without, the heartbeat must not be signed (else the
    error names ``key_hint``, the option that gives the key)."""
    try:
        conn = mavutil.mavlink_connection(url, source_system=255, source_component=190)
    except ValueError as exc:  # pymavlink's word for a string it cannot read: a usage error
        raise ConnectionStringError(f"--connect {url!r} is not a connection string: {exc}") \
            from None  # fmt: skip
    except OSError as exc:
        raise LinkError(f"cannot open {url}: {exc}") from None
    hb = conn.wait_heartbeat(timeout=min(timeout_s, 5.0))
    if hb is None and timeout_s > 5.0:
        if on_wait is not None:
            on_wait()
        hb = conn.wait_heartbeat(timeout=timeout_s - 5.0)
    if hb is None:
        conn.close()
        raise LinkError(f"no vehicle heartbeat on {url} within {timeout_s:g} s")
    frame = bytes(hb.get_msgbuf())
    signed = len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & 0x01)
    problem = None
    if key is None and signed:
        problem = f"signs its messages (MAVLink 2 signing): give {key_hint}"
    elif key is not None and not signed:
        problem = f"does not sign: {key_hint.split()[0]} needs a vehicle with that key"
    elif key is not None and not signature_ok(frame, key):
        problem = f"signs with another key than {fingerprint(key)} ({key_hint.split()[0]})"
    if problem is not None:
        conn.close()
        raise LinkError(f"the vehicle on {url} {problem}")
    if key is not None:
        sign(conn, key)
    return conn


def sign(conn: Any, key: bytes) -> None:
    """Sign what ``conn`` sends with ``key`` (from its time stamp so far on) and check what
    it receives by the vehicle's own rules (:class:`mavcontract.signing.SigningState`):
    pymavlink's check records a stream's time stamp before the signature is verified, so
    one forged frame stamped far ahead would hide the vehicle from us; ours verifies first.
    ``conn.disable_signing()`` turns both off."""
    state = SigningState(key, int(conn.mav.signing.timestamp))
    state.link(conn.mav, 1 + os.getpid() % 255)  # two gcs commands at once: two streams
    conn.mav.check_signature = lambda buf, system, component: (
        state.check(bytes(buf), system, component) is None)  # fmt: skip


def target(conn: Any) -> tuple[int, int]:
    """(system, component) of the vehicle ``conn`` heard (component 1, the
    autopilot, when pymavlink left it 0)."""
    return conn.target_system, conn.target_component or 1


def _to_msg(seq: int, it: FileItem) -> Any:
    def deg(v: float) -> int:
        return int(round(v * 1e7)) if math.isfinite(v) else 0

    return M.MAVLink_mission_item_int_message(
        1, 1, seq, it.frame, it.command, 1 if seq == 0 else 0, it.autocontinue,
        *it.params, deg(it.lat), deg(it.lon), it.alt, 0,
    )  # fmt: skip


def mission_item_messages(items: list[FileItem]) -> list[Any]:
    """``items`` as the MISSION_ITEM_INT messages an upload sends (seq = index)."""
    return [_to_msg(i, it) for i, it in enumerate(items)]


def upload_mission(conn: Any, items: list[FileItem], timeout_s: float = 10.0) -> None:
    """Upload ``items``; raises :class:`LinkError` with the vehicle's MISSION_ACK reason."""
    msgs = mission_item_messages(items)
    target = conn.target_system, conn.target_component or 1
    conn.mav.mission_count_send(*target, len(msgs), 0)
    last = sent = time.monotonic()
    while time.monotonic() - last < timeout_s:
        m = conn.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"],
                            blocking=True, timeout=0.5)  # fmt: skip
        if m is None:
            if time.monotonic() - sent > RESTART_S:
                # the count, the vehicle's last request or its ACK was lost: start again
                # (the vehicle keeps its old mission until an upload is complete)
                conn.mav.mission_count_send(*target, len(msgs), 0)
                sent = time.monotonic()
            continue
        last = sent = time.monotonic()
        if m.get_type() == "MISSION_ACK":
            if m.type != M.MAV_MISSION_ACCEPTED:
                raise LinkError(f"vehicle refused the mission: {ACK_NAMES.get(m.type, m.type)}")
            return
        if 0 <= m.seq < len(msgs):
            conn.mav.send(msgs[m.seq])
    raise LinkError(f"mission upload: no answer for {timeout_s:g} s")


def download_mission(conn: Any, timeout_s: float = 10.0) -> list[Any]:
    """The vehicle's mission as MISSION_ITEM_INT messages."""
    target = conn.target_system, conn.target_component or 1
    count = None
    end = time.monotonic() + timeout_s
    while count is None and time.monotonic() < end:  # asked again if the request or count is lost
        conn.mav.mission_request_list_send(*target, 0)
        count = conn.recv_match(type="MISSION_COUNT", blocking=True, timeout=RESTART_S)
    if count is None:
        raise LinkError("mission download: no MISSION_COUNT")
    items = []
    for seq in range(count.count):
        for _ in range(5):
            conn.mav.mission_request_int_send(*target, seq, 0)
            m = conn.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=1.0)
            if m is not None and m.seq == seq:
                items.append(m)
                break
        else:
            raise LinkError(f"mission download: item {seq} never came")
    conn.mav.mission_ack_send(*target, M.MAV_MISSION_ACCEPTED, 0)
    return items


def clear_mission(conn: Any, timeout_s: float = 5.0) -> None:
    target = conn.target_system, conn.target_component or 1
    conn.mav.mission_clear_all_send(*target, 0)
    ack = conn.recv_match(type="MISSION_ACK", blocking=True, timeout=timeout_s)
    if ack is None or ack.type != M.MAV_MISSION_ACCEPTED:
        raise LinkError("the vehicle did not clear its mission")


def home_position(conn: Any, timeout_s: float) -> tuple[float, float, float] | None:
    """The vehicle's home (lat, lon deg, alt m AMSL) from HOME_POSITION, asked for with
    MAV_CMD_REQUEST_MESSAGE (None: no answer within ``timeout_s``)."""
    system, component = target(conn)
    conn.mav.command_long_send(system, component, M.MAV_CMD_REQUEST_MESSAGE, 0,
                               M.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0)  # fmt: skip
    m = conn.recv_match(type="HOME_POSITION", blocking=True, timeout=timeout_s)
    if m is None:
        return None
    return m.latitude * 1e-7, m.longitude * 1e-7, m.altitude * 1e-3
