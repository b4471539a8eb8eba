"""The ground-station side of the autopilot: identity, commands, parameters, telemetry.

What a ground station sees (see ``shared/MAVLINK.md`` for why each choice):

- HEARTBEAT from component 1 at 1 Hz (wall clock): MAV_TYPE_QUADROTOR,
  MAV_AUTOPILOT_PX4, base_mode CUSTOM_MODE_ENABLED (| SAFETY_ARMED), PX4
  custom mode (main << 16 | sub << 24), STANDBY on the ground, ACTIVE armed.
- AUTOPILOT_VERSION on request: our version, capabilities MISSION_INT |
  COMMAND_INT | PARAM_ENCODE_BYTEWISE | MAVLINK2.
- COMMAND_LONG / COMMAND_INT: every one gets a COMMAND_ACK addressed to the
  sender; REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL, ARM_DISARM,
  REQUEST_AUTOPILOT_CAPABILITIES are handled, anything else is UNSUPPORTED.
- TIMESYNC answered (tc1 = our time in ns, ts1 echoed), PING echoed.
- Parameters: PARAM_REQUEST_LIST, PARAM_REQUEST_READ (by name or index),
  PARAM_SET (validated; the PARAM_VALUE reply is the acknowledgement and
  carries the old value if refused), via :class:`ParameterStore`.
- Telemetry at PX4's default rates, on the simulation clock: ATTITUDE,
  ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD,
  SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION,
  ESTIMATOR_STATUS, BATTERY_STATUS; each rate settable with SET_MESSAGE_INTERVAL.
- Missions: the full upload/download/clear/set-current protocol with
  re-requests and timeouts (``autopilot.flight.mission``), MISSION_CURRENT at
  1 Hz; the mission persists in the state directory if one is given.
- Safety: ARM is refused (COMMAND_ACK DENIED, STATUSTEXT "Preflight Fail:
  why") while ``arm_check`` names a failing pre-arm check (force arm, param2
  21196, skips them); the SYS_STATUS pre-arm bit is the same check. The sim
  time of the last HEARTBEAT from a MAV_TYPE_GCS sender is kept for the
  link-loss failsafe. BATTERY_STATUS (0.5 Hz) and the SYS_STATUS battery
  fields forward what the vehicle's battery reports.
- Switch telemetry: NAMED_VALUE_FLOAT ``P``, ``Psi``, ``law`` (0 Euler,
  1 geometric), ``tier`` (0-2) and ``E_J`` (rotor energy since arming [J],
  ``mavcontract.energy``) at 10 Hz, and a STATUSTEXT for every warning, switch
  and switch-back, with its time, P and Psi (:func:`event_text`).
- Replay telemetry (``gcs replay``): POSITION_TARGET_LOCAL_NED, the
  reference the controller flew this step (x, v, a NED; yaw, yaw rate; every
  field valid), at LOCAL_POSITION_NED's rate so the two pair
  up; DEBUG_VECT ``SUP`` = (P, Psi, flight time [s]) on every step the
  supervisor ran, off by default (a ground station asks for it with
  SET_MESSAGE_INTERVAL; ``gcs fly`` asks for every step).

Several endpoints at once (by default UDP 14550 for ground stations and
14540 for API clients, as PX4 SITL); each answers on the address that talked.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.control.rotation import quat_to_euler
from autopilot.flight.manager import MAX_SPEED_M_S
from autopilot.flight.mission import Limits, MissionServer
from autopilot.flight.modes import PX4_MODES, REQUEST_OF_PX4, Mode, Request
from autopilot.link.vehicle_signing import VehicleSigning
from autopilot.parameters import ParameterStore
from autopilot.supervisor import Event, Law
from mavcontract import __version__
from mavcontract.geodesy import ned_to_geodetic
from mavcontract.hil import BatteryReading
from mavcontract.modes import decode_custom_mode, encode_custom_mode
from mavcontract.presets import Home
from mavcontract.streams import LAW_CODES, SUPERVISOR_VECT, event_text, law_fault_text
from mavcontract.udp import Endpoint, mavlink

__all__ = ["GcsLink", "Snapshot"]

M = mavlink
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
)
MODE_COMMANDS = {
    M.MAV_CMD_NAV_TAKEOFF: Request.TAKEOFF,
    M.MAV_CMD_NAV_LAND: Request.LAND,
    M.MAV_CMD_NAV_RETURN_TO_LAUNCH: Request.RTL,
    M.MAV_CMD_MISSION_START: Request.MISSION,
}

#: message id -> default interval [s] (PX4 "normal" stream rates; ours for the switch values)
DEFAULT_INTERVALS = {
    M.MAVLINK_MSG_ID_ATTITUDE: 1 / 15,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 1 / 10,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 1 / 5,
    M.MAVLINK_MSG_ID_VFR_HUD: 1 / 4,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 1.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 1.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 1.0,
    M.MAVLINK_MSG_ID_DEBUG_VECT: -1.0,  # off unless asked: per-step supervisor indices
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_HOME_POSITION: 2.0,
    M.MAVLINK_MSG_ID_ESTIMATOR_STATUS: 2.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 1 / 10,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 2.0,
}
#: POSITION_TARGET_LOCAL_NED type_mask: no "ignore" bit and FORCE_SET clear, i.e. position,
#: velocity, acceleration (not force), yaw and yaw rate are all valid
TARGET_TYPE_MASK = 0
SENSORS = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | M.MAV_SYS_STATUS_SENSOR_GPS
)


def flight_sw_version() -> int:
    """major << 24 | minor << 16 | patch << 8 | 255 (official release)."""
    major, minor, patch = (int(x) for x in __version__.split(".")[:3])
    return major << 24 | minor << 16 | patch << 8 | 255


@dataclass
class Snapshot:
    """What telemetry reports at one control step (sim time ``t`` [s])."""

    t: float
    armed: bool
    flying: bool
    done: bool
    state: np.ndarray | None  # estimate (13,), NED / FRD
    aligned: bool
    healthy: bool
    p: float
    psi: float
    law: Law
    tier: int
    gps_fix: int
    satellites: int
    innovation: dict[str, float]
    mode: Mode = Mode.STANDBY
    reference: np.ndarray | None = None  # Reference vector (14,) flown this step, NED
    t_flight: float | None = None  # supervisor time [s] of this step (None: it did not run)
    energy_j: float = 0.0  # rotor energy since arming [J]
    prearm_ok: bool = False
    battery: BatteryReading | None = None


class GcsLink:
    """All ground-station endpoints of one autopilot."""

    def __init__(
        self, urls: list[str], params: ParameterStore, home: Home, system_id: int = 1,
        component_id: int = 1, signing: VehicleSigning | None = None,
        mission_path: Path | None = None,
    ) -> None:  # fmt: skip
        self.endpoints = [Endpoint(u, system_id, component_id) for u in urls]
        self.system_id = system_id
        self.signing = signing  # MAVLink 2 signing (off unless a key is given or installed)
        if signing is not None:
            signing.apply(self.endpoints)
        self.params = params
        self.home = home
        self.intervals = dict(DEFAULT_INTERVALS)
        self._next_send: dict[int, float] = {}
        self._next_heartbeat = 0.0
        self._t0_wall = time.monotonic()
        home_e7 = (int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)))
        self.missions = MissionServer(home_e7, lambda: Limits.from_params(params.get),
                                      mission_path)  # fmt: skip
        #: why arming is refused now (None: it is not); set by the autopilot
        self.arm_check: Callable[[], str | None] = lambda: None
        self.gcs_heartbeat_t: float | None = None  # sim time of the last GCS HEARTBEAT
        self.gcs_heartbeat_wall = 0.0  # and its wall time (time.monotonic)
        self._mission_ep: Endpoint | None = None  # where the upload in progress came from
        self.arm_request: bool | None = None  # set by ARM_DISARM, read by the autopilot
        self.mode_requests: list[tuple[Request, Endpoint]] = []  # read by the autopilot
        self.speed_requests: list[float] = []  # DO_CHANGE_SPEED [m/s], read by the autopilot
        self._statustext_id = 0  # of the last chunked STATUSTEXT
        self.mission_complete = False
        self.rejected = 0  # messages that could not be handled
        self.errors: dict[str, int] = {}  # their exception types, counted
        self.force_disarm = False
        self._snapshot: Snapshot | None = None

    def close(self) -> None:
        if self.signing is not None:
            self.signing.save(force=True)
        for ep in self.endpoints:
            ep.close()

    # -- helpers -------------------------------------------------------------
    def _boot_ms(self, t: float) -> int:
        return int(t * 1000.0) & 0xFFFFFFFF

    def _all(self, msg: Any) -> None:
        for ep in self.endpoints:
            ep.send(msg)

    def custom_mode(self, snap: Snapshot | None) -> int:
        if snap is None:
            mode = PX4_MODES[Mode.STANDBY]
        elif snap.mode is Mode.REFERENCE and snap.done:
            mode = PX4_MODES[Mode.HOLD]
        else:
            mode = PX4_MODES[snap.mode]
        return encode_custom_mode(mode)

    # -- periodic ---------------------------------------------------------------
    def heartbeat(self) -> None:
        """HEARTBEAT to every endpoint if a second (wall) has passed."""
        now = time.monotonic()
        if now < self._next_heartbeat:
            return
        self._next_heartbeat = now + 1.0
        if self.signing is not None:
            self.signing.save()  # the time stamp, every SAVE_S
        snap = self._snapshot
        armed = snap is not None and snap.armed
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        status = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
        for ep in self.endpoints:
            ep.mav.heartbeat_send(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                  self.custom_mode(snap), status)  # fmt: skip

    def telemetry(self, snap: Snapshot) -> None:
        """Send every stream that is due at sim time ``snap.t``."""
        self._snapshot = snap
        for msg_id, interval in self.intervals.items():
            if interval <= 0:
                continue
            due = self._next_send.get(msg_id, 0.0)
            if snap.t + 1e-9 < due:
                continue
            self._next_send[msg_id] = max(due + interval, snap.t)
            for msg in self._stream(msg_id, snap):
                self._all(msg)

    def _stream(self, msg_id: int, s: Snapshot) -> list[Any]:
        mav = self.endpoints[0].mav if self.endpoints else M.MAVLink(None)
        ms = self._boot_ms(s.t)
        if msg_id == M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT:
            values = (("P", s.p), ("Psi", s.psi), ("law", LAW_CODES[s.law]),
                      ("tier", float(s.tier)), ("E_J", s.energy_j))  # fmt: skip
            return [mav.named_value_float_encode(ms, name.encode(), float(v)) for name, v in values]
        if msg_id == M.MAVLINK_MSG_ID_SYS_STATUS:
            return [self._sys_status(mav, s)]
        if msg_id == M.MAVLINK_MSG_ID_BATTERY_STATUS:
            return [] if s.battery is None else [_battery_status(mav, s.battery)]
        if msg_id == M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            flying = s.flying and s.mode is not Mode.STANDBY
            landed = M.MAV_LANDED_STATE_IN_AIR if flying else M.MAV_LANDED_STATE_ON_GROUND
            return [mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, landed)]
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            return [self._home_position(mav)]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            return [self._mission_current(mav, s)]
        if msg_id == M.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            r = s.innovation
            flags = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_POS_HORIZ_ABS
            return [mav.estimator_status_encode(
                int(s.t * 1e6), flags if s.aligned else 0, r.get("gps", 0.0), r.get("gps", 0.0),
                r.get("baro", 0.0), r.get("mag", 0.0), 0.0, 0.0, 0.0, 0.0)]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_DEBUG_VECT:
            if s.t_flight is None:
                return []
            return [mav.debug_vect_encode(SUPERVISOR_VECT.encode(), int(s.t * 1e6), s.p, s.psi,
                                          s.t_flight)]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            if s.reference is None:
                return []
            ref = s.reference
            return [mav.position_target_local_ned_encode(
                ms, M.MAV_FRAME_LOCAL_NED, TARGET_TYPE_MASK, *map(float, ref[0:9]),
                float(ref[12]), float(ref[13]))]  # fmt: skip
        if s.state is None:
            return []
        x, v, q, w = s.state[0:3], s.state[3:6], s.state[6:10], s.state[10:13]
        roll, pitch, yaw = quat_to_euler(q)
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE:
            return [mav.attitude_encode(ms, roll, pitch, yaw, *map(float, w))]
        if msg_id == M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return [mav.attitude_quaternion_encode(ms, float(q[3]), float(q[0]), float(q[1]),
                                                   float(q[2]), *map(float, w))]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return [mav.local_position_ned_encode(ms, *map(float, x), *map(float, v))]
        if msg_id in (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_GPS_RAW_INT):
            lat, lon, alt = ned_to_geodetic(x, self.home)
            hdg = int(round(math.degrees(yaw) % 360.0 * 100.0))
            if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
                cog = int(round(math.degrees(math.atan2(v[1], v[0])) % 360.0 * 100.0))
                return [mav.gps_raw_int_encode(
                    int(s.t * 1e6), s.gps_fix, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                    30, 50, int(math.hypot(v[0], v[1]) * 100), cog, s.satellites)]  # fmt: skip
            return [mav.global_position_int_encode(
                ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000), int(-x[2] * 1000),
                *(int(c * 100) for c in v), hdg)]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_VFR_HUD:
            return [mav.vfr_hud_encode(0.0, float(math.hypot(v[0], v[1])),
                                       int(math.degrees(yaw) % 360), 0, float(-x[2]),
                                       float(-v[2]))]  # fmt: skip
        return []

    def _sys_status(self, mav: Any, s: Snapshot) -> Any:
        present = SENSORS | M.MAV_SYS_STATUS_PREARM_CHECK | M.MAV_SYS_STATUS_SENSOR_BATTERY
        health = SENSORS if s.healthy else SENSORS & ~M.MAV_SYS_STATUS_SENSOR_GPS
        health |= M.MAV_SYS_STATUS_PREARM_CHECK if s.prearm_ok else 0
        b = s.battery
        if b is None or not math.isfinite(b.remaining):
            volts_mv, centi_a, pct = 65535, -1, -1
        else:
            volts_mv, centi_a = int(round(b.voltage_v * 1000)), int(round(b.current_a * 100))
            pct = int(math.floor(b.remaining * 100))
            low = self.params.get("BAT_LOW_THR")
            health |= M.MAV_SYS_STATUS_SENSOR_BATTERY if b.remaining >= low else 0
        return mav.sys_status_encode(present, SENSORS | M.MAV_SYS_STATUS_SENSOR_BATTERY, health,
                                     0, volts_mv, centi_a, pct, 0, 0, 0, 0, 0, 0)  # fmt: skip

    def _mission_current(self, mav: Any, s: Snapshot | None) -> Any:
        ms = self.missions
        if not ms.items:
            state = M.MISSION_STATE_NO_MISSION
        elif self.mission_complete:
            state = M.MISSION_STATE_COMPLETE
        elif s is not None and s.mode is Mode.MISSION:
            state = M.MISSION_STATE_ACTIVE
        else:
            state = M.MISSION_STATE_NOT_STARTED
        return mav.mission_current_encode(ms.current, len(ms.items), state, 0)

    def _home_position(self, mav: Any) -> Any:
        h = self.home
        return mav.home_position_encode(int(h.lat_deg * 1e7), int(h.lon_deg * 1e7),
                                        int(h.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0)  # fmt: skip

    def event(self, e: Event) -> None:
        """A STATUSTEXT (severity NOTICE) for a supervisor event."""
        if e.kind == "law_fault":
            text, sev = law_fault_text(e.t, e.reason), M.MAV_SEVERITY_CRITICAL
        else:
            text = event_text(e.kind, e.t, e.p, e.psi, e.law)
            sev = M.MAV_SEVERITY_WARNING if e.kind == "warning" else M.MAV_SEVERITY_NOTICE
        self.say(text, sev)

    def say(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> None:
        """A STATUSTEXT to every ground station. Over 50 characters it goes as MAVLink 2
        chunks (same non-zero ``id``, ``chunk_seq`` 0, 1, ...; the last chunk shorter
        than 50, empty if need be), which QGC and MAVProxy put back together."""
        raw = text.encode("utf-8", "replace")
        if len(raw) <= 50:
            chunks, chunk_id = [raw], 0
        else:
            chunks = [raw[i : i + 50] for i in range(0, len(raw), 50)]
            if len(chunks[-1]) == 50:
                chunks.append(b"")
            self._statustext_id = self._statustext_id % 65535 + 1
            chunk_id = self._statustext_id
        for ep in self.endpoints:
            for seq, chunk in enumerate(chunks):
                ep.mav.statustext_send(severity, chunk, chunk_id, seq)

    # -- incoming ------------------------------------------------------------------
    def poll(self) -> None:
        """Handle whatever the ground stations sent (no waiting); mission re-requests."""
        if self._mission_ep is not None:
            self._reply(self._mission_ep, self.missions.tick(time.monotonic()))
            if self.missions.upload is None:
                self._mission_done(self._mission_ep)
        for ep in self.endpoints:
            for _ in range(50):  # bounded per call: a flood cannot starve the control loop
                before = ep.datagrams_in
                msgs = ep.recv(0.0)
                if ep.datagrams_in == before:
                    break  # nothing waiting (a garbage datagram must not hide the good ones)
                with ep.answering(ep.last_sender):
                    for m in msgs:
                        try:
                            self._handle(ep, m)
                        except Exception as exc:  # noqa: BLE001
                            # one bad message must never stop the autopilot: count, say, go on
                            # (``errors`` by type: the fuzz tests fail on any unexpected one)
                            self.rejected += 1
                            name = type(exc).__name__
                            self.errors[name] = self.errors.get(name, 0) + 1
                            self.say(f"ignored {m.get_type()}: {exc}"[:50], M.MAV_SEVERITY_WARNING)

    def _handle(self, ep: Endpoint, m: Any) -> None:
        kind = m.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            self._command(ep, m)
        elif kind == "PARAM_REQUEST_LIST":
            for i in range(self.params.count):
                self._param_value(ep, self.params.defs[i].name)
        elif kind == "PARAM_REQUEST_READ":
            self._param_read(ep, m)
        elif kind == "PARAM_SET":
            self._param_set(ep, m)
        elif kind.startswith("MISSION_"):
            self._mission(ep, m, kind)
        elif kind == "SET_MODE":
            req = REQUEST_OF_PX4.get(decode_custom_mode(int(m.custom_mode)))
            if req is not None:
                self.mode_requests.append((req, ep))
        elif kind == "HEARTBEAT" and m.type == M.MAV_TYPE_GCS:
            self.gcs_heartbeat_t = self._snapshot.t if self._snapshot is not None else 0.0
            self.gcs_heartbeat_wall = time.monotonic()
        elif kind == "TIMESYNC" and m.tc1 == 0:
            ep.mav.timesync_send(time.monotonic_ns(), m.ts1)
        elif kind == "SETUP_SIGNING" and self.signing is not None:
            if m.target_system == self.system_id:
                self.say(self.signing.on_setup_signing(m, self.endpoints, ep))
        elif kind == "PING" and m.target_system == 0:
            ep.mav.ping_send(m.time_usec, m.seq, m.get_srcSystem(), m.get_srcComponent())

    # missions
    def _reply(self, ep: Endpoint, out: list[tuple[str, dict]]) -> None:
        for name, kwargs in out:
            getattr(ep.mav, name + "_send")(**kwargs)

    def _mission(self, ep: Endpoint, m: Any, kind: str) -> None:
        peer = (m.get_srcSystem(), m.get_srcComponent())
        ms = self.missions
        now = time.monotonic()
        if kind == "MISSION_COUNT":
            self._reply(ep, ms.on_count(m, peer, now))
            self._mission_ep = ep if ms.upload is not None else self._mission_ep
            if ms.upload is None:
                self._mission_done(ep)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._reply(ep, ms.on_item(m, peer, now))
            if ms.upload is None:
                self._mission_done(ep)
        elif kind == "MISSION_REQUEST_LIST":
            self._reply(ep, ms.on_request_list(m, peer))
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._reply(ep, ms.on_request(m, peer, as_int=kind == "MISSION_REQUEST_INT"))
        elif kind == "MISSION_CLEAR_ALL":
            self._reply(ep, ms.on_clear(m, peer))
        elif kind == "MISSION_SET_CURRENT" and ms.set_current(int(m.seq)):
            ep.send(self._mission_current(ep.mav, self._snapshot))

    def item_reached(self, seq: int) -> None:
        """MISSION_ITEM_REACHED, and the next item becomes current."""
        for ep in self.endpoints:
            ep.mav.mission_item_reached_send(seq)
        if seq + 1 < len(self.missions.items):
            self.missions.current = seq + 1
        nav = [it.seq for it in self.missions.items if it.command != 178]
        if nav and seq >= nav[-1]:
            self.mission_complete = True

    def _mission_done(self, ep: Endpoint) -> None:
        if self._mission_ep is not None and self.missions.last_result:
            self.say(self.missions.last_result)
            self.missions.last_result = ""
        self._mission_ep = None

    # parameters
    def _param_value(self, ep: Endpoint, name: str) -> None:
        value, ptype = self.params.encode(name)
        ep.mav.param_value_send(name.encode(), value, ptype, self.params.count,
                                self.params.index(name))  # fmt: skip

    def _param_read(self, ep: Endpoint, m: Any) -> None:
        if m.param_index >= 0:
            if m.param_index < self.params.count:
                self._param_value(ep, self.params.defs[m.param_index].name)
            return
        name = _param_name(m.param_id)
        if name in self.params._by_name:
            self._param_value(ep, name)

    def _param_set(self, ep: Endpoint, m: Any) -> None:
        name = _param_name(m.param_id)
        if name not in self.params._by_name:
            return  # PX4 stays silent on unknown names; the client times out
        value = self.params.decode(name, m.param_value, m.param_type)
        reason = self.params.set(name, value)
        self._param_value(ep, name)  # the new value, or the old one if refused
        if reason:
            self.say(f"param refused: {reason}", M.MAV_SEVERITY_WARNING)

    # commands
    def _command(self, ep: Endpoint, m: Any) -> None:
        cmd = m.command
        result = M.MAV_RESULT_UNSUPPORTED
        then: list[Any] = []  # sent after the COMMAND_ACK, as clients expect
        p = (m.param1, m.param2, m.param3, m.param4)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            result, then = self._request_message(ep, p[0])
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, then = self._request_message(ep, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(_whole(p[0]), p[1])
        elif cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = _whole(p[0])
            interval = self.intervals.get(msg_id)
            us = -1 if interval is None or interval <= 0 else min(int(interval * 1e6), 2**31 - 1)
            if 0 <= msg_id <= 0xFFFF:  # else no such message: UNSUPPORTED, nothing to pack
                then = [ep.mav.message_interval_encode(msg_id, us)]
                result = M.MAV_RESULT_ACCEPTED
        elif cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.missions.set_current(_whole(p[0]))
            result = M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED
            then = [self._mission_current(ep.mav, self._snapshot)] if ok else []
        elif cmd in MODE_COMMANDS:
            self.mode_requests.append((MODE_COMMANDS[cmd], ep))
            result = M.MAV_RESULT_ACCEPTED  # carried out next step; refusals come as STATUSTEXT
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            req = REQUEST_OF_PX4.get((_whole(p[1]), _whole(p[2])))
            if req is None:
                result = M.MAV_RESULT_UNSUPPORTED
            else:
                self.mode_requests.append((req, ep))
                result = M.MAV_RESULT_ACCEPTED
        elif cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            result = self._change_speed(p[1])
        elif cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = p[1] == 21196.0  # NaN (MAVSDK's "unset") is not a force
            armed = self._snapshot is not None and self._snapshot.armed
            why = self.arm_check() if p[0] > 0.5 and not armed and not force else None
            if why:
                result = M.MAV_RESULT_DENIED
                self.say(f"Preflight Fail: {why}", M.MAV_SEVERITY_CRITICAL)
            else:
                self.arm_request, self.force_disarm = p[0] > 0.5, force
                result = M.MAV_RESULT_ACCEPTED  # the autopilot may still refuse: STATUSTEXT
        ep.mav.command_ack_send(cmd, result, 0, 0, m.get_srcSystem(), m.get_srcComponent())
        for msg in then:
            ep.send(msg)

    def _change_speed(self, speed_m_s: float) -> int:
        """DO_CHANGE_SPEED param2: a speed [m/s] (any speed type: we fly ground speed);
        -1 means no change, as in the MAVLink definition."""
        if speed_m_s == -1.0:
            return M.MAV_RESULT_ACCEPTED
        if not (math.isfinite(speed_m_s) and 0.1 <= speed_m_s <= MAX_SPEED_M_S):
            return M.MAV_RESULT_DENIED
        self.speed_requests.append(float(speed_m_s))
        return M.MAV_RESULT_ACCEPTED

    def _request_message(self, ep: Endpoint, raw_id: float) -> tuple[int, list[Any]]:
        msg_id = _whole(raw_id)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            version = ep.mav.autopilot_version_encode(
                CAPABILITIES, flight_sw_version(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
            )
            return M.MAV_RESULT_ACCEPTED, [version]
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [self._home_position(ep.mav)]
        if msg_id in self.intervals and self._snapshot is not None:
            return M.MAV_RESULT_ACCEPTED, self._stream(msg_id, self._snapshot)
        return M.MAV_RESULT_UNSUPPORTED, []

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in DEFAULT_INTERVALS or not math.isfinite(interval_us):
            return (
                M.MAV_RESULT_UNSUPPORTED if msg_id not in DEFAULT_INTERVALS else M.MAV_RESULT_DENIED
            )
        if interval_us == 0:
            self.intervals[msg_id] = DEFAULT_INTERVALS[msg_id]
        elif interval_us < 0:
            self.intervals[msg_id] = -1.0
        else:
            self.intervals[msg_id] = interval_us * 1e-6
        self._next_send.pop(msg_id, None)
        return M.MAV_RESULT_ACCEPTED


def _battery_status(mav: Any, b: BatteryReading) -> Any:
    """BATTERY_STATUS for ground stations: the pack total in voltages[0], rest unused."""
    pct = int(math.floor(b.remaining * 100)) if math.isfinite(b.remaining) else -1
    volts = [min(int(round(b.voltage_v * 1000)), 65534)] + [65535] * 9
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO,
                                     32767, volts, int(round(b.current_a * 100)),
                                     int(round(b.consumed_mah)), int(round(b.energy_j / 100)),
                                     pct)  # fmt: skip


def _whole(value: float) -> int:
    """A command parameter as a whole number (-1 for NaN, inf or a fraction)."""
    return int(value) if math.isfinite(value) and value == int(value) else -1


def _param_name(raw: Any) -> str:
    """param_id as text: null-padded, no terminator when it is 16 characters."""
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]
