"""``gcs fly``: upload a mission, arm, fly it, land, disarm; watch the switched law.

The flight is driven as a ground station drives a PX4 vehicle: MISSION upload,
ARM_DISARM, DO_SET_MODE AUTO.MISSION, then it watches MISSION_ITEM_REACHED,
the switch events (STATUSTEXT) and the switch values (NAMED_VALUE_FLOAT P,
Psi, law, tier), and waits for the landing and the disarm. Everything the
link brings in is recorded as a tlog (:mod:`gcs.tlog`) and fed to a
:class:`~gcs.flightlog.FlightRecord`, the same code ``gcs replay`` runs on
the tlog: RMSE and energy come from there. Before arming it asks for what
replay needs (SET_MESSAGE_INTERVAL: the supervisor indices every control step,
position and reference at ``TRACK_HZ``) and reads the switching thresholds
(PARAM_REQUEST_READ), so they are in the tlog.
"""

from __future__ import annotations

import contextlib
import select
import socket
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from gcs.flightlog import FlightRecord, event_line, is_switch_event
from gcs.link import LinkError, connect, upload_mission
from gcs.missionfile import MissionFile
from gcs.statustext import StatusTexts
from gcs.tlog import record
from mavcontract.presets import get_preset
from mavcontract.streams import SUPERVISOR_VECT, law_name, tier_name

__all__ = ["FlightSummary", "fly_mission"]

M = mavutil.mavlink
TRACK_HZ = 10.0  # LOCAL_POSITION_NED and POSITION_TARGET_LOCAL_NED rate asked for (RMSE)
RCVBUF_BYTES = 4 << 20  # UDP receive buffer: a lost SUP sample would spoil the what-if
COMMAND_TRIES = 5


@dataclass
class FlightSummary:
    completed: bool = False
    duration_s: float = 0.0  # vehicle seconds the reference was flown (else: to the disarm)
    items: int = 0
    last_nav: int = 0  # seq of the last navigation item: reaching it completes the mission
    nav_items: int = 0
    nav_seqs: frozenset[int] = frozenset()  # the navigation items' seqs
    reached: list[int] = field(default_factory=list)  # every item reported reached
    switches: int = 0
    events: list[str] = field(default_factory=list)
    max_alt_m: float = 0.0
    tlog: str | None = None
    record: FlightRecord = field(default_factory=FlightRecord, repr=False)

    @property
    def reached_nav(self) -> int:
        """Navigation items reached (the vehicle reports speed items reached too)."""
        return len(self.nav_seqs.intersection(self.reached))

    def as_dict(self) -> dict[str, object]:
        rec = self.record.summary()
        return {
            "completed": self.completed, "duration_s": round(self.duration_s, 2),
            "items": self.items, "nav_items": self.nav_items, "reached": self.reached_nav,
            "items_reached": len(self.reached),  # every item reported reached (as replay counts)
            "switches": self.switches,
            "events": self.events, "max_alt_m": round(self.max_alt_m, 2),
            "rmse_m": rec["rmse_m"], "energy_kj": rec["energy_kj"], "tlog": self.tlog,
        }  # fmt: skip


def _command(conn: Any, cmd: int, *p: float) -> int:
    """Send a COMMAND_LONG until it is acknowledged (5 tries, 1 s each, as MAVSDK retries)."""
    for attempt in range(COMMAND_TRIES):
        conn.mav.command_long_send(conn.target_system, 1, cmd, attempt,
                                   *(list(p) + [0.0] * (7 - len(p))))  # fmt: skip
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0,
                              condition=f"COMMAND_ACK.command=={cmd}")  # fmt: skip
        if ack is not None:
            return int(ack.result)
    raise LinkError(f"no answer to command {cmd}")


def fly_mission(
    url: str, mission: MissionFile, tlog: Path | None, timeout_s: float,
    say: Callable[[str], None], startup_s: float = 0.0,
    hooks: Sequence[Callable[[Any, Any], None]] = (), signing_key: bytes | None = None,
) -> FlightSummary:  # fmt: skip
    """Fly ``mission`` on the vehicle at ``url``; ``say`` gets every line to show.
    ``startup_s``: how long a vehicle just started may take to send its first
    heartbeat (a first run compiles its kernels), if longer than ``timeout_s``;
    ``hooks``: more pymavlink message hooks (``--web``'s feed); ``signing_key``: sign
    with it (``gcs.link.connect``)."""
    conn = connect(url, max(timeout_s, startup_s),
                   lambda: say("waiting for the vehicle's heartbeat (a first start "
                               "compiles its kernels: about a minute)"), signing_key)  # fmt: skip
    with contextlib.suppress(AttributeError, OSError):  # room for a burst at --speed max
        conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RCVBUF_BYTES)
    nav = [i for i, it in enumerate(mission.items) if it.command != 178]
    summary = FlightSummary(items=len(mission.items), last_nav=nav[-1] if nav else 0,
                            nav_items=len(nav), nav_seqs=frozenset(nav),
                            tlog=str(tlog) if tlog else None)  # fmt: skip
    conn.message_hooks.append(lambda _conn, msg: summary.record.add(msg))
    conn.message_hooks.extend(hooks)
    stop_recording = record(conn, tlog)[1] if tlog is not None else None
    heard = conn.messages.get("HEARTBEAT")  # the one connect() waited for, before the hooks:
    if heard is not None:  # the tlog and the record begin with the vehicle still disarmed
        for hook in list(conn.message_hooks):
            hook(conn, heard)
    try:
        _wait_armable(conn, timeout_s)
        upload_mission(conn, mission.items, timeout_s)
        say(f"mission of {len(mission.items)} items uploaded")
        _ask_for_replay_data(conn, say)
        if _command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, 1) != M.MAV_RESULT_ACCEPTED:
            raise LinkError("the vehicle refused to arm")
        if _command(conn, M.MAV_CMD_DO_SET_MODE, 1 | 128, 4, 4) != M.MAV_RESULT_ACCEPTED:
            raise LinkError("the vehicle refused AUTO.MISSION")
        say("armed, AUTO.MISSION")
        _watch(conn, summary, timeout_s, say)
    finally:
        if stop_recording is not None:
            stop_recording()
        conn.close()
    return summary


def _ask_for_replay_data(conn: Any, say: Callable[[str], None]) -> None:
    """Streams and parameters ``gcs replay`` needs, into the tlog (refusals are noted)."""
    from gcs.replay import THRESHOLDS, supervisor_param_names

    step_us = get_preset("paper").sim.ts_s * 1e6
    rates = {M.MAVLINK_MSG_ID_DEBUG_VECT: step_us,
             M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1e6 / TRACK_HZ,
             M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1e6 / TRACK_HZ}  # fmt: skip
    for msg_id, interval_us in rates.items():
        if (
            _command(conn, M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
            != M.MAV_RESULT_ACCEPTED
        ):
            say(f"note: the vehicle refused stream {msg_id} (replay: {SUPERVISOR_VECT}, track)")
    names = [n for n, f in supervisor_param_names().items() if f in THRESHOLDS]
    for name in [*names, "SW_VARIANT"]:
        conn.mav.param_request_read_send(conn.target_system, 1, name.encode(), -1)


def _wait_armable(conn: Any, timeout_s: float) -> None:
    end = time.monotonic() + max(timeout_s, 30.0)
    while time.monotonic() < end:
        st = conn.recv_match(type="SYS_STATUS", blocking=True, timeout=1)
        if st is not None and st.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK:
            return
    raise LinkError("the vehicle never became ready to arm (estimator not aligned)")


class _Watch:
    """What the flight has shown so far; :meth:`on` takes each message, says what is
    worth saying, and sets ``done`` at the landing and disarm after the mission."""

    def __init__(self, s: FlightSummary, say: Callable[[str], None]) -> None:
        self.s, self.say = s, say
        self.values: dict[str, float] = {}
        self.start_ms: int | None = None
        self.last_ms = 0
        self.next_status = 0.0
        self.mission_complete = False  # MISSION_CURRENT said COMPLETE (a lost ITEM_REACHED is ok)
        self.armed_seen = False
        self.done = False
        self.texts = StatusTexts()  # long texts come in chunks

    def on(self, m: Any) -> None:
        kind, s = m.get_type(), self.s
        if kind == "GLOBAL_POSITION_INT":
            self._position(m)
        elif kind == "MISSION_CURRENT":
            self.mission_complete |= m.mission_state == M.MISSION_STATE_COMPLETE
        elif kind == "NAMED_VALUE_FLOAT":
            self.values[m.name] = m.value
        elif kind == "MISSION_ITEM_REACHED":
            if m.seq not in s.reached:
                s.reached.append(m.seq)
        elif kind == "STATUSTEXT":
            text = self.texts.add(m)
            if text is not None:
                self._text(text)
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self._heartbeat(m)

    def _heartbeat(self, m: Any) -> None:
        """Done at the disarm after the flight: the mission's end, or a failsafe's
        landing (then not completed)."""
        s = self.s
        if m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED:
            self.armed_seen = True
        elif self.armed_seen or s.reached or self.mission_complete:
            s.completed = s.last_nav in s.reached or self.mission_complete
            flown = s.record.duration_s()  # the reference's span, as gcs replay gives it
            span_ms = self.last_ms - (self.start_ms or self.last_ms)
            s.duration_s = flown if flown is not None else span_ms / 1e3
            self.say("landed and disarmed")
            self.done = True

    def _position(self, m: Any) -> None:
        self.last_ms = m.time_boot_ms
        self.start_ms = self.start_ms if self.start_ms is not None else m.time_boot_ms
        alt = m.relative_alt / 1000.0
        self.s.max_alt_m = max(self.s.max_alt_m, alt)
        if time.monotonic() >= self.next_status:
            self.next_status = time.monotonic() + 1.0
            v = self.values
            self.say(f"  item {self.s.reached_nav}/{self.s.nav_items}  at {m.lat * 1e-7:.6f},"
                     f"{m.lon * 1e-7:.6f}  alt {alt:5.1f} m  law {law_name(v.get('law', 0.0)):<9} "
                     f"P {v.get('P', 0.0):6.3f}  Psi {v.get('Psi', 0.0):5.2f}  "
                     f"tier {tier_name(v.get('tier', 0.0))}")  # fmt: skip

    def _text(self, text: str) -> None:
        """Switch events into the summary; every other text (modes, items, failsafes,
        refusals) is the vehicle speaking, shown as it comes."""
        if is_switch_event(text):
            self.s.events.append(text)
            self.s.switches += text.startswith("switch")
            self.say(event_line(text))
            return
        self.say(f"vehicle: {text}")
        if "refused" in text:
            raise LinkError(f"the vehicle refused: {text}")


def _watch(conn: Any, s: FlightSummary, timeout_s: float, say: Callable[[str], None]) -> None:
    """Wait on the link's socket (select) and hand every message to a :class:`_Watch`
    until the vehicle has landed and disarmed; LinkError after ``timeout_s`` of silence."""
    watch = _Watch(s, say)
    last_heard = time.monotonic()
    while not watch.done:
        select.select([conn.port], [], [], 1.0)
        now = time.monotonic()
        while (m := conn.recv_msg()) is not None and not watch.done:
            last_heard = now
            watch.on(m)
        if now - last_heard > timeout_s:
            raise LinkError(f"the vehicle went silent for {timeout_s:g} s")
