"""The ground-station side of the autopilot: identity, commands, parameters, telemetry.

What a ground station sees (see ``shared/MAVLINK.md`` for why each choice):

- HEARTBEAT from component 1 at 1 Hz (wall clock): MAV_TYPE_QUADROTOR,
  MAV_AUTOPILOT_PX4, base_mode CUSTOM_MODE_ENABLED (| SAFETY_ARMED), PX4
  custom mode (main << 16 | sub << 24), STANDBY on the ground, ACTIVE armed.
- AUTOPILOT_VERSION on request: our version, capabilities MISSION_INT |
  COMMAND_INT | PARAM_ENCODE_BYTEWISE | MAVLINK2.
- COMMAND_LONG / COMMAND_INT: every one gets a COMMAND_ACK addressed to the
  sender; REQUEST_MESSAGE, SET/GET_MESSAGE_INTERVAL, ARM_DISARM,
  REQUEST_AUTOPILOT_CAPABILITIES are handled, INJECT_FAILURE is relayed to
  the vehicle (:mod:`autopilot.link.failure`: its ACK is the vehicle's),
  anything else is UNSUPPORTED.
- TIMESYNC answered (tc1 = our time in ns, ts1 echoed), PING echoed.
- Parameters: PARAM_REQUEST_READ (by name or index), PARAM_SET (validated;
  the PARAM_VALUE reply is the acknowledgement and carries the old value if
  refused), via :class:`ParameterStore`. PARAM_REQUEST_LIST is answered at a
  bounded rate, as PX4 paces its parameter stream: ``PARAM_BURST`` values
  every ``PARAM_BURST_S`` of wall time, shared by the peers asking; a
  repeated request joins the answer under way (it goes on until every
  parameter has been sent once more after the latest request), so a flood of
  requests costs no more output than one.
- OFFBOARD setpoints (SET_POSITION_TARGET_LOCAL_NED / GLOBAL_INT) and Go to
  (DO_REPOSITION) are read by ``autopilot.link.offboard``.
- Telemetry at PX4's default rates, on the simulation clock: ATTITUDE,
  ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, LOCAL_POSITION_NED, VFR_HUD,
  SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE, HOME_POSITION,
  ESTIMATOR_STATUS, BATTERY_STATUS; each rate settable with SET_MESSAGE_INTERVAL.
  GPS_RAW_INT is the receiver's last fix with its accuracy
  (:mod:`autopilot.link.gps`); HIL_STATE_QUATERNION, off unless asked, is
  the vehicle's ground truth (:mod:`autopilot.link.truth`). SYS_STATUS
  clears the health bit of a GPS, baro or mag that stopped reporting.
- Missions: the full upload/download/clear/set-current protocol with
  re-requests and timeouts (``autopilot.flight.mission``), for the mission,
  fence and rally lists (one server each, by mission_type; MISSION_CLEAR_ALL
  of type ALL clears the three); MISSION_CURRENT at 1 Hz and at every change
  of the current item, with PX4's mission_state (the autopilot sets the
  current item, the start and the end: :meth:`current_changed`); the lists
  persist in the state directory if one is given.
  MISSION_REQUEST_LIST gets at most one MISSION_COUNT per peer every
  ``MISSION_LIST_MIN_S``; one asked for sooner is answered when that is over.
- Commands that ask the autopilot for something (ARM_DISARM, NAV_TAKEOFF /
  LAND / RETURN_TO_LAUNCH, MISSION_START, DO_SET_MODE, DO_CHANGE_SPEED,
  DO_SET_ACTUATOR: :mod:`autopilot.link.actuators`, reported in
  ACTUATOR_OUTPUT_STATUS at 1 Hz; DO_REPOSITION) are
  carried out when they arrive (:class:`Vehicle`); the COMMAND_ACK says what
  happened: ACCEPTED, DENIED (not possible now: not armed, no mission, a
  pre-arm check) or TEMPORARILY_REJECTED (a failsafe holds a safer mode), with
  the reason as STATUSTEXT.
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
- Log download: LOG_REQUEST_LIST / DATA / END and LOG_ERASE go to
  :class:`autopilot.link.logs.LogServer` (the autopilot's flight logs, paced
  bursts from :meth:`GcsLink.tick`).

No sockets and no clock here (sans-I/O, as h11): :class:`GcsLink` takes a
message, its sender (an opaque token) and the wall time, and returns
``(destination, message)`` pairs; ``autopilot serve`` runs one on several
endpoints (by default UDP 14550 for ground stations and 14540 for API
clients, as PX4 SITL), answering each request on the address that sent it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple, Protocol

import numpy as np

from autopilot.control.rotation import quat_to_euler
from autopilot.flight.fence import FENCE_TYPE, RALLY_TYPE, validate_fence, validate_rally
from autopilot.flight.manager import MAX_SPEED_M_S
from autopilot.flight.mission import REQUEST_RETRY_S, Limits, MissionServer
from autopilot.flight.modes import PX4_MODES, REQUEST_OF_PX4, Mode, Request
from autopilot.link.actuators import ActuatorOutputs
from autopilot.link.failure import FailureRelay
from autopilot.link.fence_status import geofence_bits
from autopilot.link.gps import RawGps
from autopilot.link.logs import LOG_REQUESTS, LogServer
from autopilot.link.schedule import SLACK_S, StreamSchedule
from autopilot.link.truth import GroundTruth
from autopilot.parameters import ParameterStore
from autopilot.supervisor import Event, Law
from mavcontract import __version__
from mavcontract.frames import Encoder
from mavcontract.geodesy import ned_to_geodetic
from mavcontract.hil import BatteryReading
from mavcontract.modes import decode_custom_mode, encode_custom_mode
from mavcontract.presets import NOISE_PRESETS, Home, SensorParams
from mavcontract.streams import LAW_CODES, SUPERVISOR_VECT, event_text, law_fault_text
from mavcontract.udp import mavlink

__all__ = ["GCS", "GcsLink", "Out", "Snapshot", "Vehicle"]

M = mavlink
#: destination "every ground station" (any other destination is a peer token)
GCS = "gcs"
#: what a step of the protocol returns: (destination, message) pairs, in sending order
Out = list[tuple[Any, Any]]
# builds messages (packing is the runner's, per link); the streams sent many times a
# second as mavcontract.frames' one-struct-call layouts
_ENC = Encoder()
HEARTBEAT_S = 1.0  # wall seconds between HEARTBEATs
PARAM_BURST = 10  # PARAM_VALUE per burst, over all peers asking for the list
PARAM_BURST_S = 0.02  # wall seconds between bursts: at most 500 PARAM_VALUE/s
MISSION_LIST_MIN_S = 0.1  # wall seconds between two MISSION_COUNT answers to one peer
REACHED_REPEATS = 10  # the last MISSION_ITEM_REACHED, sent again with MISSION_CURRENT (PX4)
MAX_LIST_PEERS = 8  # list requests in progress at once (the oldest dropped beyond)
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
    M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS: 1.0,  # rotors and DO_SET_ACTUATOR outputs
    M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION: -1.0,  # ground truth, off unless asked (link/truth)
}
#: POSITION_TARGET_LOCAL_NED type_mask: no "ignore" bit and FORCE_SET clear, i.e. position,
#: velocity, acceleration (not force), yaw and yaw rate are all valid
TARGET_TYPE_MASK = 0
#: SYS_STATUS health bit of each sensor autopilot.safety.sensor_data watches
SENSOR_BITS = {"gps": M.MAV_SYS_STATUS_SENSOR_GPS, "mag": M.MAV_SYS_STATUS_SENSOR_3D_MAG,
               "baro": M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE}  # fmt: skip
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


class Checks(NamedTuple):
    """The slow part of a snapshot: estimator health, its innovation test ratios by
    sensor, and the pre-arm verdict."""

    healthy: bool
    innovation: dict[str, float]
    prearm_ok: bool


_NO_CHECKS = Checks(False, {}, False)


class Supervision(NamedTuple):
    """The supervisor's values of one control step, all DEBUG_VECT ``SUP`` carries: sim
    time [s], P, Psi, and the supervisor's own time [s] (None: it did not run)."""

    t: float
    p: float
    psi: float
    t_flight: float | None


@dataclass
class Snapshot:
    """What telemetry reports at one control step (sim time ``t`` [s]). The checks
    (:class:`Checks`) are computed only if a stream due reads them: most steps
    send only the supervisor's vector and need none."""

    t: float
    armed: bool
    flying: bool
    done: bool
    state: np.ndarray | None  # estimate (13,), NED / FRD
    aligned: bool
    p: float
    psi: float
    law: Law
    tier: int
    gps_fix: int
    satellites: int
    mode: Mode = Mode.STANDBY
    reference: np.ndarray | None = None  # Reference vector (14,) flown this step, NED
    t_flight: float | None = None  # supervisor time [s] of this step (None: it did not run)
    energy_j: float = 0.0  # rotor energy since arming [J]
    battery: BatteryReading | None = None
    rotors: tuple[float, ...] = ()  # rotor commands this step, thrust / rotor maximum
    missing: tuple[str, ...] = ()  # sensors that stopped reporting (safety.sensor_data)
    checks_of: Callable[[], Checks] = lambda: _NO_CHECKS

    @functools.cached_property
    def checks(self) -> Checks:
        return self.checks_of()

    @property
    def healthy(self) -> bool:
        return self.checks.healthy

    @property
    def innovation(self) -> dict[str, float]:
        return self.checks.innovation

    @property
    def prearm_ok(self) -> bool:
        return self.checks.prearm_ok


class Vehicle(Protocol):
    """What the link asks of the autopilot it speaks for (:class:`autopilot.node.AutopilotNode`).

    Each request is a method call; its return value decides the COMMAND_ACK,
    so a refusal is never acknowledged as accepted.
    """

    def sim_time(self) -> float:
        """Sensor time [s] of the last control step (0 before the first)."""
        ...

    def snapshot(self) -> Snapshot | None:
        """What telemetry reports now (None before the first control step)."""
        ...

    def supervision(self) -> Supervision | None:
        """The snapshot's supervisor values, without building a snapshot (None before
        the first control step): most of ``gcs fly``'s steps send only those."""
        ...

    def arm(self, want: bool, force: bool) -> tuple[int, list[tuple[str, int]]]:
        """ARM_DISARM: (MAV_RESULT, STATUSTEXTs as (text, severity))."""
        ...

    def change_mode(self, req: Request) -> tuple[int, list[tuple[str, int]]]:
        """A mode change: (MAV_RESULT, STATUSTEXTs)."""
        ...

    def change_speed(self, speed_m_s: float) -> tuple[int, list[tuple[str, int]]]:
        """DO_CHANGE_SPEED [m/s]: (MAV_RESULT, STATUSTEXTs)."""
        ...


@dataclass
class _ParamStream:
    """A PARAM_REQUEST_LIST being answered to one peer: ``left`` values to go from ``cursor``."""

    cursor: int = 0
    left: int = 0


class GcsLink:
    """The ground-station protocol of one autopilot, without sockets (sans-I/O).

    Every method takes what arrived (a message and the opaque ``peer`` token
    the runner gives for its sender) and the wall time [s], and returns
    ``(destination, message)`` pairs to send: ``GCS`` for every ground
    station, or a peer token for the sender of a request. Messages are built,
    not packed: the runner packs them per link (sequence numbers, signing).
    """

    def __init__(
        self, params: ParameterStore, home: Home, vehicle: Vehicle, system_id: int = 1,
        mission_path: Path | None = None, noise: SensorParams = NOISE_PRESETS["mems"],
    ) -> None:  # fmt: skip
        self.system_id = system_id
        self.params = params
        self.home = home
        self.vehicle = vehicle
        self.streams = StreamSchedule(DEFAULT_INTERVALS)
        self._next_heartbeat = -math.inf  # wall time [s]
        home_e7 = (int(round(home.lat_deg * 1e7)), int(round(home.lon_deg * 1e7)))
        self.missions = MissionServer(home_e7, lambda: Limits.from_params(params.get),
                                      mission_path, home.alt_m)  # fmt: skip
        state = mission_path.parent if mission_path is not None else None
        #: fence and rally lists, stored apart from the mission as PX4 does
        self.fences = MissionServer(path=state / "fence.json" if state else None,
                                    mission_type=FENCE_TYPE, validator=validate_fence)  # fmt: skip
        self.rally = MissionServer(path=state / "rally.json" if state else None,
                                   mission_type=RALLY_TYPE, validator=validate_rally)  # fmt: skip
        self.servers = (self.missions, self.fences, self.rally)  # by MAV_MISSION_TYPE
        self.actuators = ActuatorOutputs()
        #: why arming is refused now (None: it is not); set by the autopilot
        self.arm_check: Callable[[], str | None] = lambda: None
        #: SETUP_SIGNING handler (the runner's: signing lives with the links); what it did
        self.setup_signing: Callable[[Any, Any], str] | None = None
        #: SET_POSITION_TARGET_* and DO_REPOSITION handlers (autopilot.link.offboard)
        self.setpoint: Callable[[Any], list[tuple[str, int]]] | None = None
        self.reposition: Callable[[Any], tuple[int, list[tuple[str, int]]]] | None = None
        #: log download (LOG_REQUEST_*: autopilot.link.logs); set by the autopilot
        self.logs: LogServer | None = None
        self.gcs_heartbeat_t: float | None = None  # sim time of the last GCS HEARTBEAT
        self.gcs_heartbeat_wall = 0.0  # and its wall time [s]
        self._param_streams: dict[Any, _ParamStream] = {}
        self._next_param_wall = -math.inf
        self._mission_lists: dict[Any, tuple[float, Any]] = {}  # peer -> (last answer, pending)
        self._statustext_id = 0  # of the last chunked STATUSTEXT
        self.mission_complete = False  # the mission was flown to its end (MISSION_STATE_COMPLETE)
        self.mission_started = False  # it has flown since it was uploaded or restarted
        self.last_reached = -1  # the last MISSION_ITEM_REACHED (-1: none since the upload)
        self._reached_repeats = 0  # times it is sent again beside MISSION_CURRENT
        self.truth = GroundTruth()  # the vehicle's HIL_STATE_QUATERNION, set by the autopilot
        self.gps = RawGps(noise)  # its last HIL_GPS, set by the autopilot
        #: MAV_CMD_INJECT_FAILURE relay to the vehicle (None: refused as UNSUPPORTED)
        self.failures: FailureRelay | None = None
        self.rejected = 0  # messages that could not be handled
        self.errors: dict[str, int] = {}  # their exception types, counted

    # -- helpers -------------------------------------------------------------
    def custom_mode(self, snap: Snapshot | None) -> int:
        if snap is None:
            mode = PX4_MODES[Mode.STANDBY]
        elif snap.mode is Mode.REFERENCE and snap.done:
            mode = PX4_MODES[Mode.HOLD]
        else:
            mode = PX4_MODES[snap.mode]
        return encode_custom_mode(mode)

    # -- timed -----------------------------------------------------------------
    def tick(self, wall: float) -> Out:
        """HEARTBEAT once a second (wall), mission re-requests, paced list answers."""
        out: Out = []
        if wall >= self._next_heartbeat:
            self._next_heartbeat = wall + HEARTBEAT_S
            snap = self.vehicle.snapshot()
            armed = snap is not None and snap.armed
            base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                M.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0
            )
            status = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
            beat = _ENC.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, base,
                                         self.custom_mode(snap), status)  # fmt: skip
            out.append((GCS, beat))
        for ms in self.servers:
            up = ms.upload
            if up is not None:
                self._reply(out, up.reply_to, ms.tick(wall))
                if ms.upload is None:
                    self._mission_done(out, ms, up.reply_to)
        if self._param_streams and wall >= self._next_param_wall:
            self._param_burst(out, wall)
        if self._mission_lists:
            self._mission_list_due(out, wall)
        if self.failures is not None:
            out += self.failures.tick(wall)
        if self.logs is not None and self.logs.busy:
            out += self.logs.tick(wall)
        return out

    def state_changed(self) -> None:
        """Armed, disarmed or a new mode: the HEARTBEAT and the landed state
        (EXTENDED_SYS_STATE) go out now, not at their next period, so a ground station
        never sees the vehicle disarmed yet still in the air."""
        self.next_heartbeat_now()
        self.streams.send_now(M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE)

    def next_heartbeat_now(self) -> None:
        """Send the next HEARTBEAT at the next :meth:`tick` (the mode changed)."""
        self._next_heartbeat = -math.inf

    def next_wake(self) -> float:
        """Wall time [s] :meth:`tick` next has something to do."""
        wake = self._next_heartbeat
        if self._param_streams:
            wake = min(wake, self._next_param_wall)
        for ms in self.servers:
            if ms.upload is not None:
                wake = min(wake, ms.upload.last_request + REQUEST_RETRY_S)
        for last, pending in self._mission_lists.values():
            if pending is not None:
                wake = min(wake, last + MISSION_LIST_MIN_S)
        if self.failures is not None:
            wake = min(wake, self.failures.next_wake())
        if self.logs is not None:
            wake = min(wake, self.logs.next_wake())
        return wake

    def telemetry(self, t: float) -> Out:
        """Every stream due at sim time ``t`` [s]; the snapshot is built only if one is."""
        if t + SLACK_S < self.streams.next_due:
            return []
        sup = self.vehicle.supervision()
        if sup is None:
            return []
        due = self.streams.take_due(t)
        if due == _SUPERVISOR_ONLY:
            return [(GCS, msg) for msg in _supervisor_vect(sup)]
        snap = self.vehicle.snapshot()
        assert snap is not None  # as sup: a control step has run
        return [(GCS, msg) for msg_id in due for msg in self._stream(msg_id, snap)]

    def _stream(self, msg_id: int, s: Snapshot) -> list[Any]:
        mav = _ENC
        ms = int(s.t * 1000.0) & 0xFFFFFFFF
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
            return [self._home_position()]
        if msg_id == M.MAVLINK_MSG_ID_MISSION_CURRENT:
            if self._reached_repeats > 0 and self.last_reached >= 0:  # PX4: 10 more times
                self._reached_repeats -= 1
                reached = mav.mission_item_reached_encode(self.last_reached)
                return [self._mission_current(s), reached]
            return [self._mission_current(s)]
        if msg_id == M.MAVLINK_MSG_ID_ACTUATOR_OUTPUT_STATUS:
            return [self.actuators.status(mav, s.t, s.rotors)]
        if msg_id == M.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            r = s.innovation
            flags = M.ESTIMATOR_ATTITUDE | M.ESTIMATOR_VELOCITY_HORIZ | M.ESTIMATOR_POS_HORIZ_ABS
            if "gps" in s.missing:  # dead reckoning: no absolute position or velocity aiding
                flags = M.ESTIMATOR_ATTITUDE
            return [mav.estimator_status_encode(
                int(s.t * 1e6), flags if s.aligned else 0, r.get("gps", 0.0), r.get("gps", 0.0),
                r.get("baro", 0.0), r.get("mag", 0.0), 0.0, 0.0, 0.0, 0.0)]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_DEBUG_VECT:
            return _supervisor_vect(Supervision(s.t, s.p, s.psi, s.t_flight))
        if msg_id == M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED:
            if s.reference is None:
                return []
            ref = s.reference
            return [mav.position_target_local_ned_encode(
                ms, M.MAV_FRAME_LOCAL_NED, TARGET_TYPE_MASK, *map(float, ref[0:9]),
                float(ref[12]), float(ref[13]))]  # fmt: skip
        if msg_id == M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:
            return self.truth.stream()
        if msg_id == M.MAVLINK_MSG_ID_GPS_RAW_INT:
            return self.gps.message(s.gps_fix)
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
        if msg_id == M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            lat, lon, alt = ned_to_geodetic(x, self.home)
            hdg = int(round(math.degrees(yaw) % 360.0 * 100.0))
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
        for kind in s.missing:
            health &= ~SENSOR_BITS[kind]
        b = s.battery
        if b is None or not math.isfinite(b.remaining):
            volts_mv, centi_a, pct = 65535, -1, -1
        else:
            volts_mv, centi_a = int(round(b.voltage_v * 1000)), int(round(b.current_a * 100))
            pct = int(math.floor(b.remaining * 100))
            low = self.params.preset.safety.bat_low
            health |= M.MAV_SYS_STATUS_SENSOR_BATTERY if b.remaining >= low else 0
        safety = self.params.preset.safety
        fence = geofence_bits(s.state, safety.fence_hor_m, safety.fence_ver_m)
        enabled = SENSORS | M.MAV_SYS_STATUS_SENSOR_BATTERY | fence[1]
        return mav.sys_status_encode(present | fence[0], enabled, health | fence[2],
                                     0, volts_mv, centi_a, pct, 0, 0, 0, 0, 0, 0)  # fmt: skip

    def _mission_current(self, s: Snapshot | None) -> Any:
        """MISSION_CURRENT as PX4 sends it: the item flown to (after the end, the last),
        and the state: NOT_STARTED until the mission flies, ACTIVE in MISSION mode,
        PAUSED in any other mode before its end, COMPLETE once flown to its end."""
        ms = self.missions
        if not ms.items:
            state = M.MISSION_STATE_NO_MISSION
        elif self.mission_complete:
            state = M.MISSION_STATE_COMPLETE
        elif s is not None and s.mode is Mode.MISSION:
            state = M.MISSION_STATE_ACTIVE
        elif self.mission_started:
            state = M.MISSION_STATE_PAUSED
        else:
            state = M.MISSION_STATE_NOT_STARTED
        return _ENC.mission_current_encode(ms.current, len(ms.items), state, 0)

    def _home_position(self) -> Any:
        h = self.home
        return _ENC.home_position_encode(int(h.lat_deg * 1e7), int(h.lon_deg * 1e7),
                                        int(h.alt_m * 1000), 0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0],
                                        0.0, 0.0, 0.0)  # fmt: skip

    def event(self, e: Event) -> Out:
        """A STATUSTEXT (severity NOTICE) for a supervisor event."""
        if e.kind == "law_fault":
            text, sev = law_fault_text(e.t, e.reason), M.MAV_SEVERITY_CRITICAL
        else:
            text = event_text(e.kind, e.t, e.p, e.psi, e.law)
            sev = M.MAV_SEVERITY_WARNING if e.kind == "warning" else M.MAV_SEVERITY_NOTICE
        return self.say(text, sev)

    def say(self, text: str, severity: int = M.MAV_SEVERITY_INFO) -> Out:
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
        return [(GCS, _ENC.statustext_encode(severity, chunk, chunk_id, seq))
                for seq, chunk in enumerate(chunks)]  # fmt: skip

    # -- incoming ------------------------------------------------------------------
    def handle(self, m: Any, peer: Any, wall: float) -> Out:
        """What to send for one message from a ground station (``peer``: its sender)."""
        out: Out = []
        try:
            self._handle(m, peer, wall, out)
        except Exception as exc:  # noqa: BLE001
            # one bad message must never stop the autopilot: count, say, go on
            # (``errors`` by type: the fuzz tests fail on any unexpected one)
            self.rejected += 1
            name = type(exc).__name__
            self.errors[name] = self.errors.get(name, 0) + 1
            out += self.say(f"ignored {m.get_type()}: {exc}"[:50], M.MAV_SEVERITY_WARNING)
        return out

    def _handle(self, m: Any, peer: Any, wall: float, out: Out) -> None:
        kind = m.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            if m.command == M.MAV_CMD_INJECT_FAILURE and self.failures is not None:
                enabled = bool(self.params.preset.system.failure_injection)
                now, texts = self.failures.request(m, peer, enabled, wall)
                out += self._texts(texts) + now
            else:
                self._command(m, peer, out)
        elif kind == "PARAM_REQUEST_LIST":
            self._param_list(peer)
        elif kind == "PARAM_REQUEST_READ":
            self._param_read(m, peer, out)
        elif kind == "PARAM_SET":
            self._param_set(m, peer, out)
        elif kind.startswith("MISSION_"):
            self._mission(m, kind, peer, wall, out)
        elif kind == "SET_MODE":
            req = REQUEST_OF_PX4.get(decode_custom_mode(int(m.custom_mode)))
            if req is not None:
                out += self._texts(self.vehicle.change_mode(req)[1])
        elif kind.startswith("SET_POSITION_TARGET_") and self.setpoint is not None:
            out += self._texts(self.setpoint(m))
        elif kind == "HEARTBEAT" and m.type == M.MAV_TYPE_GCS:
            self.gcs_heartbeat_t = self.vehicle.sim_time()
            self.gcs_heartbeat_wall = wall
        elif kind == "TIMESYNC" and m.tc1 == 0:
            out.append((peer, _ENC.timesync_encode(int(wall * 1e9), m.ts1)))
        elif kind == "SETUP_SIGNING" and self.setup_signing is not None:
            if m.target_system == self.system_id:
                out += self.say(self.setup_signing(m, peer))
        elif kind in LOG_REQUESTS and self.logs is not None:
            out += self.logs.handle(m, peer, wall)
        elif kind == "PING" and m.target_system == 0:
            out.append((peer, _ENC.ping_encode(m.time_usec, m.seq, m.get_srcSystem(),
                                               m.get_srcComponent())))  # fmt: skip

    def _texts(self, texts: list[tuple[str, int]]) -> Out:
        out: Out = []
        for text, severity in texts:
            out += self.say(text, severity)
        return out

    # missions
    def _reply(self, out: Out, peer: Any, msgs: list[tuple[str, dict]]) -> None:
        for name, kwargs in msgs:
            out.append((peer, getattr(_ENC, name + "_encode")(**kwargs)))

    def _mission(self, m: Any, kind: str, peer: Any, wall: float, out: Out) -> None:
        sender = (m.get_srcSystem(), m.get_srcComponent())
        mission_type = getattr(m, "mission_type", 0)
        if kind == "MISSION_CLEAR_ALL" and mission_type == M.MAV_MISSION_TYPE_ALL:
            for server in self.servers[1:]:
                server.on_clear(m, sender)
            mission_type = 0  # the ACK: the mission's, after the others are cleared
        ms = self.servers[mission_type] if 0 <= mission_type < 3 else self.missions
        if kind == "MISSION_COUNT":
            self._reply(out, peer, ms.on_count(m, sender, wall))
            if ms.upload is not None and ms.upload.peer == sender:  # ours, not one refused
                ms.upload.reply_to = peer
            if ms.upload is None:
                self._mission_done(out, ms, peer)
        elif kind in ("MISSION_ITEM_INT", "MISSION_ITEM"):
            self._reply(out, peer, ms.on_item(m, sender, wall))
            if ms.upload is None:
                self._mission_done(out, ms, peer)
        elif kind == "MISSION_REQUEST_LIST":
            last, _pending = self._mission_lists.get(peer, (-math.inf, None))
            if wall - last >= MISSION_LIST_MIN_S:
                self._mission_lists[peer] = (wall, None)
                self._reply(out, peer, ms.on_request_list(m, sender))
            else:  # answered a moment ago: one more answer when the pause is over
                self._mission_lists[peer] = (last, (m, sender))
            while len(self._mission_lists) > MAX_LIST_PEERS:
                del self._mission_lists[next(iter(self._mission_lists))]
        elif kind in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
            self._reply(out, peer, ms.on_request(m, sender, as_int=kind == "MISSION_REQUEST_INT"))
        elif kind == "MISSION_CLEAR_ALL":
            self._reply(out, peer, ms.on_clear(m, sender))
        elif kind == "MISSION_SET_CURRENT" and ms.set_current(int(m.seq)):
            out.append((peer, self._mission_current(self.vehicle.snapshot())))

    def _mission_list_due(self, out: Out, wall: float) -> None:
        for peer, (last, pending) in list(self._mission_lists.items()):
            if wall - last < MISSION_LIST_MIN_S:
                continue
            if pending is None:
                del self._mission_lists[peer]  # quiet for a while: forget the peer
                continue
            m, sender = pending
            self._mission_lists[peer] = (wall, None)
            self._reply(out, peer, self.missions.on_request_list(m, sender))

    def item_reached(self, seq: int) -> Out:
        """MISSION_ITEM_REACHED now, and again beside the next ``REACHED_REPEATS``
        MISSION_CURRENT (PX4 does so: a client that lost it still sees the end); the
        autopilot sets the current item and the end."""
        self.last_reached, self._reached_repeats = seq, REACHED_REPEATS
        return [(GCS, _ENC.mission_item_reached_encode(seq))]

    def current_changed(self, seq: int) -> Out:
        """The item flown to is now ``seq``: MISSION_CURRENT at once, as PX4 sends it."""
        if 0 <= seq < len(self.missions.items):
            self.missions.current = seq
        return [(GCS, self._mission_current(self.vehicle.snapshot()))]

    def _mission_done(self, out: Out, ms: MissionServer, peer: Any = None) -> None:
        if peer is not None and ms.last_result:
            out += self.say(ms.last_result)
            ms.last_result = ""

    # parameters
    def _param_value(self, name: str) -> Any:
        value, ptype = self.params.encode(name)
        return _ENC.param_value_encode(name.encode(), value, ptype, self.params.count,
                                       self.params.index(name))  # fmt: skip

    def _param_list(self, peer: Any) -> None:
        """Start a paced answer to ``peer``, or let a repeated request join the one under
        way: it goes on from where it is until every parameter has been sent once more."""
        stream = self._param_streams.pop(peer, None) or _ParamStream()
        stream.left = self.params.count
        self._param_streams[peer] = stream  # the newest last
        while len(self._param_streams) > MAX_LIST_PEERS:
            del self._param_streams[next(iter(self._param_streams))]

    def _param_burst(self, out: Out, wall: float) -> None:
        """Up to ``PARAM_BURST`` PARAM_VALUE, shared by the peers, every ``PARAM_BURST_S``."""
        budget = PARAM_BURST
        count = self.params.count
        while budget > 0 and self._param_streams:
            for peer, stream in list(self._param_streams.items()):
                if budget == 0:
                    break
                out.append((peer, self._param_value(self.params.defs[stream.cursor].name)))
                stream.cursor = (stream.cursor + 1) % count
                stream.left -= 1
                budget -= 1
                if stream.left <= 0:
                    del self._param_streams[peer]
        self._next_param_wall = wall + PARAM_BURST_S

    def _param_read(self, m: Any, peer: Any, out: Out) -> None:
        if m.param_index >= 0:
            if m.param_index < self.params.count:
                out.append((peer, self._param_value(self.params.defs[m.param_index].name)))
            return
        name = _param_name(m.param_id)
        if name in self.params:
            out.append((peer, self._param_value(name)))

    def _param_set(self, m: Any, peer: Any, out: Out) -> None:
        name = _param_name(m.param_id)
        if name not in self.params:
            return  # PX4 stays silent on unknown names; the client times out
        reason = self.params.set_wire(name, m.param_value, m.param_type)
        out.append((peer, self._param_value(name)))  # the new value, or the old one if refused
        if reason:
            out += self.say(f"param refused: {reason}", M.MAV_SEVERITY_WARNING)

    # commands
    def _command(self, m: Any, peer: Any, out: Out) -> None:
        cmd, kind = m.command, m.get_type()
        result = M.MAV_RESULT_UNSUPPORTED
        then: list[Any] = []  # sent after the COMMAND_ACK, as clients expect
        texts: list[tuple[str, int]] = []
        p = (m.param1, m.param2, m.param3, m.param4)
        if cmd == M.MAV_CMD_REQUEST_MESSAGE:
            result, then = self._request_message(p[0])
        elif cmd == M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result, then = self._request_message(M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        elif cmd == M.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self._set_interval(_whole(p[0]), p[1])
        elif cmd == M.MAV_CMD_GET_MESSAGE_INTERVAL:
            msg_id = _whole(p[0])
            interval = self.streams.intervals.get(msg_id)
            us = -1 if interval is None or interval <= 0 else min(int(interval * 1e6), 2**31 - 1)
            if 0 <= msg_id <= 0xFFFF:  # else no such message: UNSUPPORTED, nothing to pack
                then = [_ENC.message_interval_encode(msg_id, us)]
                result = M.MAV_RESULT_ACCEPTED
        elif cmd == M.MAV_CMD_DO_SET_MISSION_CURRENT:
            ok = self.missions.set_current(_whole(p[0]))
            result = M.MAV_RESULT_ACCEPTED if ok else M.MAV_RESULT_DENIED
            then = [self._mission_current(self.vehicle.snapshot())] if ok else []
        elif cmd in MODE_COMMANDS:
            result, texts = self.vehicle.change_mode(MODE_COMMANDS[cmd])
        elif cmd == M.MAV_CMD_DO_SET_MODE:
            req = REQUEST_OF_PX4.get((_whole(p[1]), _whole(p[2])))
            if req is not None:
                result, texts = self.vehicle.change_mode(req)
        elif cmd == M.MAV_CMD_DO_CHANGE_SPEED:
            result, texts = self._change_speed(p[1])
        elif cmd == M.MAV_CMD_DO_SET_ACTUATOR:
            xyz = (m.param5, m.param6, m.param7) if kind == "COMMAND_LONG" else (m.x, m.y, m.z)
            result, texts = self.actuators.command((*p, *map(float, xyz)))
        elif cmd == M.MAV_CMD_DO_REPOSITION and self.reposition is not None:
            result, texts = self.reposition(m)
        elif cmd == M.MAV_CMD_COMPONENT_ARM_DISARM:
            force = p[1] == 21196.0  # NaN (MAVSDK's "unset") is not a force
            snap = self.vehicle.snapshot()
            armed = snap is not None and snap.armed
            why = self.arm_check() if p[0] > 0.5 and not armed and not force else None
            if why:
                result = M.MAV_RESULT_DENIED
                texts = [(f"Preflight Fail: {why}", M.MAV_SEVERITY_CRITICAL)]
            else:
                result, texts = self.vehicle.arm(p[0] > 0.5, force)
        out += self._texts(texts)  # the why first: a client that stops at the ACK has it
        out.append((peer, _ENC.command_ack_encode(cmd, result, 0, 0, m.get_srcSystem(),
                                                  m.get_srcComponent())))  # fmt: skip
        out.extend((peer, msg) for msg in then)

    def _change_speed(self, speed_m_s: float) -> tuple[int, list[tuple[str, int]]]:
        """DO_CHANGE_SPEED param2: a speed [m/s] (any speed type: we fly ground speed);
        -1 means no change, as in the MAVLink definition."""
        if speed_m_s == -1.0:
            return M.MAV_RESULT_ACCEPTED, []
        if not (math.isfinite(speed_m_s) and 0.1 <= speed_m_s <= MAX_SPEED_M_S):
            return M.MAV_RESULT_DENIED, []
        return self.vehicle.change_speed(float(speed_m_s))

    def _request_message(self, raw_id: float) -> tuple[int, list[Any]]:
        msg_id = _whole(raw_id)
        if msg_id == M.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            version = _ENC.autopilot_version_encode(
                CAPABILITIES, flight_sw_version(), 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 1
            )
            return M.MAV_RESULT_ACCEPTED, [version]
        if msg_id == M.MAVLINK_MSG_ID_HOME_POSITION:
            return M.MAV_RESULT_ACCEPTED, [self._home_position()]
        if msg_id == M.MAVLINK_MSG_ID_HIL_STATE_QUATERNION:  # none yet: try again later
            truth = self.truth.request()
            return (M.MAV_RESULT_ACCEPTED if truth else M.MAV_RESULT_TEMPORARILY_REJECTED), truth
        snap = self.vehicle.snapshot() if msg_id in self.streams.intervals else None
        if snap is not None:
            return M.MAV_RESULT_ACCEPTED, self._stream(msg_id, snap)
        return M.MAV_RESULT_UNSUPPORTED, []

    def _set_interval(self, msg_id: int, interval_us: float) -> int:
        if msg_id not in DEFAULT_INTERVALS or not math.isfinite(interval_us):
            return (
                M.MAV_RESULT_UNSUPPORTED if msg_id not in DEFAULT_INTERVALS else M.MAV_RESULT_DENIED
            )
        if interval_us == 0:
            interval_s = DEFAULT_INTERVALS[msg_id]
        else:
            interval_s = -1.0 if interval_us < 0 else interval_us * 1e-6
        self.streams.set_interval(msg_id, interval_s)
        return M.MAV_RESULT_ACCEPTED


_SUPERVISOR_ONLY = [M.MAVLINK_MSG_ID_DEBUG_VECT]
_SUPERVISOR_NAME = SUPERVISOR_VECT.encode()


def _supervisor_vect(s: Supervision) -> list[Any]:
    """DEBUG_VECT ``SUP``: x = P, y = Psi, z = supervisor time [s]; time_usec the step's."""
    if s.t_flight is None:
        return []
    return [_ENC.debug_vect_encode(_SUPERVISOR_NAME, int(s.t * 1e6), s.p, s.psi, s.t_flight)]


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
