"""The autopilot as a MAVLink node without sockets or clock (sans-I/O, as h11).

:class:`AutopilotNode` takes messages and time and returns messages; it owns
no socket and reads no clock. ``autopilot serve`` feeds it from UDP and
sends what it returns; ``sim run --wire`` feeds it messages packed and decoded
in process; the tests feed it scripted exchanges.

- ``on_sim(msg, wall)``: a message from the vehicle. HIL_GPS waits for the
  step's HIL_SENSOR; HIL_SENSOR runs the control step and returns the
  HIL_ACTUATOR_CONTROLS of the same ``time_usec`` (lockstep: the autopilot's
  clock is the sensor time stamp). A HIL_SENSOR repeated with a time already
  answered (the vehicle re-requesting a lost reply) gets the same answer again
  without another step; an older one is ignored. HIL_STATE_QUATERNION (truth)
  goes to the flight log and, if a ground station asked for it, on to the
  ground (never to the controller); BATTERY_STATUS feeds the low-battery
  failsafe and the ground-station telemetry; COMMAND_ACK answers a relayed
  failure injection. Which of GPS, baro and mag still report is kept by sim
  time (:mod:`autopilot.safety.sensor_data`).
- ``on_gcs(msg, peer, wall)``: a message from a ground station
  (:class:`autopilot.link.gcs.GcsLink`); ``peer`` is the runner's token for
  its sender, used as the destination of the replies.
- ``tick(wall)``: the work after a step (failsafes, telemetry due, mission
  progress, log), HEARTBEATs, the sensor-loss check, mission re-requests and
  paced parameter lists. The reply to a step is returned by ``on_sim`` alone,
  so the runner sends it before this work and the vehicle steps meanwhile.
- ``next_wake()``: the wall time the node next needs ``tick`` (a heartbeat,
  the sensor-loss deadline, a re-request), for the runner's select timeout.

Every method returns ``(destination, message)`` pairs: :data:`SIM`, ``GCS``
(every ground station) or a peer token. ``wall`` is a monotonic clock in
seconds, used only for heartbeats, link-loss and retry timers.

Sensor loss: in lockstep no sim time passes while the vehicle is silent, so
the silence is counted in wall time: no HIL_SENSOR for
:func:`sensor_loss_wall_s` = FS_SENS_LOSS_T / speed (``--speed max`` counts
as 1x: it has no pace to scale by), never under ``SENS_LOSS_WALL_FLOOR_S``.
A vehicle that is merely slow (a busy machine, a large speed-up) sends a
step every few milliseconds and never trips it; a stopped or dead one does
within the floor. A tick long after the previous one (the autopilot itself
was stalled) only looks again: the runner reads its sockets before the next.
The failsafe then sees the silence as sim-equivalent seconds (wall x speed),
so FS_SENS_LOSS_T keeps its meaning at any speed.

Safety (``autopilot.safety``): ARM is refused while a pre-arm check fails;
every step the failsafes run and the pre-flight auto-disarm counts; what they
do is said as STATUSTEXT, printed and logged as an event.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.core import Actuation, Autopilot
from autopilot.estimation.estimator import Measurement
from autopilot.flight.fence import FenceAreas, rally_points
from autopilot.flight.manager import MissionStep
from autopilot.flight.mission import COMPONENT_ARM_DISARM, DO_SET_ACTUATOR, relative_alt
from autopilot.flight.modes import Mode, Request
from autopilot.flightlogs import LOG_DIR, FlightLogs
from autopilot.link.failure import FailureRelay
from autopilot.link.gcs import GCS, Checks, GcsLink, Out, Snapshot, Supervision
from autopilot.link.hil import gps_measurement, sensor_measurements
from autopilot.link.logs import LogServer, param_values
from autopilot.link.offboard import OffboardLink
from autopilot.parameters import ParameterStore
from autopilot.safety.guard import Notice, SafetyGuard, gcs_silence
from autopilot.safety.sensor_data import SensorData
from autopilot.supervisor import Law, Variant
from mavcontract.energy import step_power_w
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.hil import (
    ARMED_FLAG,
    BARO_BITS,
    CUSTOM_MODE_FLAG,
    MAG_BITS,
    BatteryReading,
    actuator_controls,
    battery_reading,
    decode_truth,
)
from mavcontract.presets import NOISE_PRESETS, Home, Preset
from mavcontract.trajectory import make_trajectory
from mavcontract.udp import mavlink

__all__ = [
    "SIM",
    "AutopilotNode",
    "AutopilotOptions",
    "FlightLog",
    "HilAnswerer",
    "mission_steps",
    "sensor_loss_wall_s",
]

M = mavlink
SIM = "sim"  # destination: the vehicle link
SYSTEM_ID = 1
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
HEARTBEAT_S = 1.0  # wall seconds between HEARTBEATs to the vehicle
#: the least wall time without a HIL_SENSOR that is a sensor loss [s]: a busy
#: machine may pause a live vehicle process this long
SENS_LOSS_WALL_FLOOR_S = 2.0
_ENC = M.MAVLink(None)
Texts = list[tuple[str, int]]


@dataclass
class AutopilotOptions:
    """What ``autopilot serve`` is told on its command line."""

    preset: Preset
    variant: Variant
    trajectory: str | None  # None: fly what the ground station asks (modes, missions)
    sim: str = "udpout:127.0.0.1:4560"
    gcs: list[str] = field(default_factory=lambda: ["udpout:127.0.0.1:14550"])
    home: Home = Home()
    noise: str = "mems"
    speed: float = 1.0
    log_path: Path | None = None
    state_dir: Path | None = None
    signing_key: Path | None = None  # MAVLink 2 signing on the GCS links (link/vehicle_signing)
    signing_setup_link: str | None = None  # the only GCS link SETUP_SIGNING is taken from
    system_id: int = SYSTEM_ID  # MAV_SYS_ID: SITL instance N flies as N + 1
    custom: dict[Law, str] = field(default_factory=dict)  # sides flown by a user's law
    cpu: int | None = None  # run on this CPU once the kernels are loaded (None: the OS's choice)


def sensor_loss_wall_s(loss_t: float, speed: float) -> float:
    """Wall seconds without a HIL_SENSOR that are a sensor loss, for FS_SENS_LOSS_T
    ``loss_t`` [sim s] at ``speed`` x real time (inf: ``--speed max``, counted as 1x)."""
    return max(loss_t / (speed if math.isfinite(speed) else 1.0), SENS_LOSS_WALL_FLOOR_S)


class FlightLog:
    """What the autopilot flew, one row per controller step, written as .npz at exit.

    Columns: t_flight, estimate(13), truth(13, from HIL_STATE_QUATERNION),
    reference x(3), rotor commands(4), law (0/1), P, Psi. Events go to a JSON
    list beside it.
    """

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []
        self.events: list[dict[str, object]] = []

    def save(self, path: Path) -> None:
        data = np.array(self.rows) if self.rows else np.zeros((0, 38))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, log=data, events=np.array(json.dumps(self.events)))
        tmp.replace(path)


class HilAnswerer:
    """The autopilot side of one lockstep step: HIL_GPS queued until the step's
    HIL_SENSOR, then the core runs on all of them and the reply is built."""

    def __init__(self, ap: Autopilot, home: Home) -> None:
        self.ap, self.home = ap, home
        self.f_max = ap.preset.vehicle.rotor_max_thrust_n
        self.pending: list[Measurement] = []
        self.last_fix = 0
        self.satellites = 0
        self.battery: BatteryReading | None = None
        self.last_gps_us = -1
        self.data = SensorData()  # when GPS, baro and mag last reported
        self.gps_msg: Any = None  # the last HIL_GPS

    @property
    def charge(self) -> float | None:
        """The battery's charge fraction, None before the first BATTERY_STATUS."""
        return None if self.battery is None else self.battery.remaining

    def gps(self, msg: Any) -> None:
        """Queue a fix for the next step; one the vehicle re-sent (a resent step) is dropped."""
        if msg.time_usec <= self.last_gps_us:
            return
        self.last_gps_us = int(msg.time_usec)
        self.gps_msg = msg
        self.data.seen("gps", msg.time_usec * 1e-6)
        self.pending.append(gps_measurement(msg, self.home))
        self.last_fix, self.satellites = int(msg.fix_type), int(msg.satellites_visible)

    def sensor(self, msg: Any) -> tuple[Any, Actuation]:
        """The reply to a (new) HIL_SENSOR, and what the autopilot did."""
        t = msg.time_usec * 1e-6
        bits = msg.fields_updated
        if bits & BARO_BITS == BARO_BITS:
            self.data.seen("baro", t)
        if bits & MAG_BITS == MAG_BITS:
            self.data.seen("mag", t)
        measurements = self.pending + sensor_measurements(msg, self.home)
        self.pending = []
        act = self.ap.on_sensors(t, measurements)
        f_max = self.f_max
        reply = actuator_controls(msg.time_usec, [f / f_max for f in act.rotor_thrusts_n.tolist()],
                                  act.armed)  # fmt: skip
        return reply, act


def mission_steps(items: list[Any], home: Home) -> list[MissionStep]:
    """Mission items (degE7; altitude relative, or AMSL in frames 0/5) as local NED steps."""
    kinds = {22: "takeoff", 16: "waypoint", 19: "loiter", 21: "land", 20: "rtl", 178: "speed",
             93: "delay", 177: "jump", 187: "actuator", 400: "arm"}  # fmt: skip
    out = []
    for it in items:
        kind = kinds[it.command]
        if kind == "speed":
            out.append(MissionStep("speed", it.seq, None, float(it.params[1])))
        elif kind in ("rtl", "actuator"):
            out.append(MissionStep(kind, it.seq))
        elif kind in ("delay", "arm"):
            out.append(MissionStep(kind, it.seq, None, float(it.params[0])))
        elif kind == "jump":
            out.append(MissionStep(kind, it.seq, None, float(it.params[1]),
                                   target=int(it.params[0])))  # fmt: skip
        else:
            alt = home.alt_m + relative_alt(it, home.alt_m)
            ned = geodetic_to_ned(it.x * 1e-7, it.y * 1e-7, alt, home)
            accept = float(it.params[1]) if kind == "waypoint" else 0.0
            out.append(MissionStep(kind, it.seq, ned, float(it.params[0]), accept))
    return out


def _print(text: str) -> None:
    print(f"autopilot: {text}", flush=True)


class AutopilotNode:
    """One autopilot: core, safety and ground-station protocol, driven by messages.

    Parameters
    ----------
    opts : AutopilotOptions
        Preset, law, reference, home, noise, speed and state directory (the
        links are the runner's).
    echo : callable
        Where the console lines go (default: stdout, ``autopilot: ...``).
    record : bool
        Keep a :class:`FlightLog` row per controller step (``--log``).
    autopilot : Autopilot, optional
        The core to drive (``sim run --wire`` builds its own); default one
        made from ``opts``.
    """

    def __init__(self, opts: AutopilotOptions, echo: Callable[[str], None] = _print,
                 record: bool = False, autopilot: Autopilot | None = None) -> None:  # fmt: skip
        self.opts, self.echo, self.record = opts, echo, record
        self.home = opts.home
        if autopilot is None:
            traj = make_trajectory(opts.trajectory) if opts.trajectory else None
            autopilot = Autopilot(opts.preset, opts.variant, traj, NOISE_PRESETS[opts.noise],
                                  auto_arm=traj is not None, custom=opts.custom)  # fmt: skip
        self.ap = autopilot
        self.hil = HilAnswerer(self.ap, opts.home)
        state = opts.state_dir
        self.store = ParameterStore(opts.preset, opts.variant,
                                    state / "params.json" if state else None)  # fmt: skip
        self.guard = SafetyGuard(self.store)
        self.gcs = GcsLink(self.store, opts.home, self, opts.system_id,
                           state / "mission.json" if state else None,
                           NOISE_PRESETS[opts.noise])  # fmt: skip
        self.gcs.failures = FailureRelay(SIM, opts.system_id)
        self.gcs.arm_check = lambda: self.guard.prearm(
            self.ap, self._sensors_up(), self._gps_fix(), self.gcs.missions, self.hil.charge,
            self.hil.data.missing(),
        )  # fmt: skip
        self.offboard = OffboardLink(self.ap, opts.home, opts.system_id, self.sim_time)
        self.gcs.setpoint, self.gcs.reposition = self.offboard.setpoint, self.reposition
        self.log = FlightLog()
        # one tlog per arming in the state dir, served over LOG_REQUEST_* (autopilot.flightlogs)
        self.flightlogs = FlightLogs(state / LOG_DIR if state else None, opts.system_id)
        self.gcs.logs = LogServer(self.flightlogs, opts.system_id)
        self._log_armed = False
        self.telemetry_on = bool(opts.gcs)  # no ground-station link: no streams to build
        self.speed = opts.speed
        self._applied = -1  # parameters applied (store version); -1: apply on the first step
        self._mission_version = -1
        self._lists_version = (-1, -1, -1)  # fence, rally, current item set by a GCS
        self.last_us = -1  # time_usec of the last step answered
        self._last_reply: Any = None
        self.act: Actuation | None = None  # of the last step
        self.truth = np.full(13, np.nan)
        self._sensor_wall = -math.inf  # wall time of the last HIL_SENSOR
        self._tick_wall = -math.inf  # wall time of the last tick
        self.sensors_lost = False
        self._next_sim_heartbeat = -math.inf
        self.energy_j = 0.0  # rotor energy [J] since the arming at _energy_arm [s]
        self._energy_arm: float | None = None
        self._shown: tuple[bool, Mode] | None = None  # (armed, mode) the last step showed
        self._after: Actuation | None = None  # a step whose follow-up work is still to do
        self._snap: Snapshot | None = None  # cache, cleared whenever the state changes

    # -- what the ground-station link asks (autopilot.link.gcs.Vehicle) -------------
    def sim_time(self) -> float:
        return max(self.last_us, 0) * 1e-6

    def snapshot(self) -> Snapshot | None:
        if self.act is None:
            return None
        if self._snap is None:
            self._snap = self._build_snapshot(self.act, self.last_us * 1e-6)
        return self._snap

    def supervision(self) -> Supervision | None:
        if self.act is None:
            return None
        if self._snap is not None:
            s = self._snap
            return Supervision(s.t, s.p, s.psi, s.t_flight)
        return self._supervision_of(self.act, self.last_us * 1e-6)

    def arm(self, want: bool, force: bool) -> tuple[int, Texts]:
        ap, t = self.ap, self.sim_time()
        self._snap = None
        if want:
            if ap.armed:
                return M.MAV_RESULT_ACCEPTED, []
            if ap.arm(t):
                texts = [("armed", M.MAV_SEVERITY_INFO)]
                if ap.mode is not Mode.STANDBY:  # a takeoff asked before the arm flies now
                    self.echo(f"t={t:.2f} s mode {ap.mode.value}")
                    texts.append((f"mode {ap.mode.value}", M.MAV_SEVERITY_INFO))
                return M.MAV_RESULT_ACCEPTED, texts
            return M.MAV_RESULT_DENIED, [("arming refused: estimator not aligned",
                                          M.MAV_SEVERITY_WARNING)]  # fmt: skip
        if not ap.armed:
            return M.MAV_RESULT_ACCEPTED, []
        if force:
            ap.disarm()
            return M.MAV_RESULT_ACCEPTED, [("disarmed (forced)", M.MAV_SEVERITY_WARNING)]
        if ap.mode is Mode.STANDBY:  # armed on the ground, motors idle
            ap.disarm()
            return M.MAV_RESULT_ACCEPTED, [("disarmed", M.MAV_SEVERITY_INFO)]
        return M.MAV_RESULT_DENIED, [("disarm refused in flight (force: param2 = 21196)",
                                      M.MAV_SEVERITY_WARNING)]  # fmt: skip

    def change_mode(self, req: Request) -> tuple[int, Texts]:
        """A mode change: ACCEPTED and done, TEMPORARILY_REJECTED while a failsafe holds
        a safer mode, DENIED when it is not possible (not armed, no mission...)."""
        ap, t = self.ap, self.sim_time()
        self._sync()  # a mission uploaded just before its MISSION_START is the one flown
        blocked = self.guard.blocks(req) if ap.armed else None
        reason = blocked or ap.request(req, t)
        self._snap = None
        if ap.manager is not None:
            self.gcs.mission_started = ap.manager.mission_started
            self.gcs.mission_complete = ap.manager.mission_finished
        if reason:
            self.echo(f"{req.value} refused: {reason}")
            # PX4 answers a mode that cannot run now (OFFBOARD with no stream) so
            temporary = blocked or req is Request.OFFBOARD
            result = M.MAV_RESULT_TEMPORARILY_REJECTED if temporary else M.MAV_RESULT_DENIED
            return result, [(f"{req.value} refused: {reason}", M.MAV_SEVERITY_WARNING)]
        self.echo(f"t={t:.2f} s mode {ap.mode.value}")
        return M.MAV_RESULT_ACCEPTED, [(f"mode {ap.mode.value}", M.MAV_SEVERITY_INFO)]

    def reposition(self, m: Any) -> tuple[int, Texts]:
        """DO_REPOSITION (Go to, ``autopilot.link.offboard``): refused while a failsafe
        holds a mode safer than HOLD."""
        blocked = self.guard.blocks(Request.HOLD) if self.ap.armed else None
        if blocked:
            return M.MAV_RESULT_TEMPORARILY_REJECTED, [(f"go to refused: {blocked}"[:50],
                                                        M.MAV_SEVERITY_WARNING)]  # fmt: skip
        result, texts = self.offboard.reposition(m)
        self._snap = None
        for text, _ in texts:
            self.echo(f"t={self.sim_time():.2f} s {text}")
        return result, texts

    def change_speed(self, speed_m_s: float) -> tuple[int, Texts]:
        t = self.sim_time()
        reason = self.ap.change_speed(speed_m_s, t)
        text = f"speed {speed_m_s:g} m/s" + (f" refused: {reason}" if reason else "")
        self.echo(f"t={t:.2f} s {text}")
        sev = M.MAV_SEVERITY_WARNING if reason else M.MAV_SEVERITY_INFO
        return (M.MAV_RESULT_DENIED if reason else M.MAV_RESULT_ACCEPTED), [(text, sev)]

    # -- input ---------------------------------------------------------------------
    def start(self) -> Out:
        """What to say once at start: what loading the state files found."""
        out: Out = []
        for note in self.store.warnings + self.gcs.missions.notes:
            self.echo(note)
            sev = M.MAV_SEVERITY_WARNING if "ignored" in note else M.MAV_SEVERITY_INFO
            out += self.gcs.say(note, sev)
            self.log.events.append({"t": 0.0, "kind": "state", "text": note})
        return out

    def on_sim(self, m: Any, wall: float) -> Out:
        """A message from the vehicle; the actuator reply if it was a step's HIL_SENSOR."""
        kind = m.get_type()
        if kind == "HIL_SENSOR":
            return self._step(m, wall)
        if kind == "HIL_GPS":
            self.hil.gps(m)
            self.gcs.gps.latest = self.hil.gps_msg
        elif kind == "HIL_STATE_QUATERNION":  # truth: for the log and the ground-truth stream
            self.gcs.truth.latest = m
            if self.record:
                self.truth = decode_truth(m, self.home)
        elif kind == "BATTERY_STATUS":
            self.hil.battery = battery_reading(m)
        elif kind == "COMMAND_ACK" and self.gcs.failures is not None:
            return self.gcs.failures.on_vehicle_ack(m)  # a relayed failure injection
        return []

    def on_gcs(self, m: Any, peer: Any, wall: float) -> Out:
        """A message from a ground station (``peer``: its sender); the replies."""
        out = self._follow_up(wall) if self._after is not None else []
        return out + self._logged(self.gcs.handle(m, peer, wall))

    def tick(self, wall: float) -> Out:
        """Whatever is due at ``wall``: a step's follow-up, heartbeats, sensor loss, timers."""
        out = self._follow_up(wall) if self._after is not None else []
        if wall >= self._next_sim_heartbeat:
            self._next_sim_heartbeat = wall + HEARTBEAT_S
            armed = self.ap.armed
            state = M.MAV_STATE_ACTIVE if armed else M.MAV_STATE_STANDBY
            mode = CUSTOM_MODE_FLAG | (ARMED_FLAG if armed else 0)
            beat = _ENC.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, mode, 0,
                                         state)  # fmt: skip
            out.append((SIM, beat))
        # a long gap since the last tick is our own stall (a busy machine, SIGSTOP), not
        # the vehicle's silence: look at the sockets again before calling it a loss
        stalled = wall - self._tick_wall > 0.5 * SENS_LOSS_WALL_FLOOR_S
        self._tick_wall = wall
        lost = not self.sensors_lost and not stalled and wall > self._loss_deadline()
        later = self._sensor_loss(wall) if lost else []
        self.flightlogs.flush_due(wall)
        self._show_state()  # a change since the last step (a command, a sensor-loss failsafe)
        return out + self._logged(later + self.gcs.tick(wall))

    def next_wake(self) -> float:
        """Wall time [s] :meth:`tick` next has something to do."""
        if self._after is not None:
            return -math.inf
        wake = min(self._next_sim_heartbeat, self.gcs.next_wake())
        return wake if self.sensors_lost else min(wake, self._loss_deadline())

    # -- the step ---------------------------------------------------------------------
    def _sensors_up(self) -> bool:
        return self.last_us >= 0 and not self.sensors_lost

    def _gps_fix(self) -> int:
        """The receiver's fix type now: 0 (no GPS) once its fixes stopped."""
        return 0 if "gps" in self.hil.data.lost else self.hil.last_fix

    def _loss_deadline(self) -> float:
        if self.last_us < 0:
            return math.inf  # no sensors yet: nothing to lose
        loss_s = self.store.preset.safety.sensor_loss_s
        return self._sensor_wall + sensor_loss_wall_s(loss_s, self.speed)

    def _sync(self) -> None:
        """Apply changed parameters and a new mission before they are needed."""
        ap, store, gcs = self.ap, self.store, self.gcs
        if store.version != self._applied:
            ap.apply(store.preset, store.variant)  # the takeoff altitude too
            self._applied = store.version
        if gcs.missions.version != self._mission_version and ap.manager is not None:
            self._mission_version = gcs.missions.version
            ap.manager.mission = mission_steps(gcs.missions.items, self.home)
            ap.manager.set_start(gcs.missions.current)  # the item uploaded as current
            gcs.mission_complete = gcs.mission_started = False
            gcs.last_reached = -1
        lists = (gcs.fences.version, gcs.rally.version, gcs.missions.version_current)
        if lists != self._lists_version and ap.manager is not None:
            self._sync_lists(lists)

    def _sync_lists(self, lists: tuple[int, int, int]) -> None:
        """A new fence (enforced from now on), rally list (RTL's choices) or current item."""
        gcs, manager = self.gcs, self.ap.manager
        assert manager is not None
        fence = FenceAreas(gcs.fences.items, self.home) if gcs.fences.items else None
        self.guard.fence = fence.violation_m if fence is not None else None
        manager.rally = rally_points(gcs.rally.items, self.home)
        if lists[2] != self._lists_version[2]:
            manager.set_start(gcs.missions.current)
            gcs.mission_complete = False  # a new start: not flown to its end yet
            if manager.mode is Mode.MISSION and self.ap.estimate is not None:
                manager.request_restart(self.sim_time(), self.ap.estimate)
        self._lists_version = lists

    def _step(self, m: Any, wall: float) -> Out:
        out = self._follow_up(wall) if self._after is not None else []
        self._sensor_wall = wall
        t_us = m.time_usec
        if self.sensors_lost:
            self.sensors_lost = False
            self.echo(f"sensors back at t={t_us * 1e-6:.2f} s")
        if t_us == self.last_us and self._last_reply is not None:
            out.append((SIM, self._last_reply))  # a re-request: the same answer
            return out
        if t_us < self.last_us:
            return out  # stale
        self._sync()
        self.last_us = t_us
        self._last_reply, act = self.hil.sensor(m)
        self.act, self._after, self._snap = act, act, None
        out.append((SIM, self._last_reply))
        return out

    def _follow_up(self, wall: float) -> Out:
        """The rest of a step, after its reply: energy, failsafes, telemetry, mission, log."""
        act, self._after = self._after, None
        assert act is not None
        ap, gcs = self.ap, self.gcs
        t = self.last_us * 1e-6
        if ap.t_arm != self._energy_arm:
            self.energy_j, self._energy_arm = 0.0, ap.t_arm
        if act.armed:
            veh = ap.preset.vehicle
            power = step_power_w(act.rotor_thrusts_n.tolist(), veh.yaw_coeff_m, veh.k_f)
            self.energy_j += power * ap.ts
        mode_before = ap.mode
        data = self.hil.data
        out = self._sensor_data(t)
        hb = gcs_silence(t, gcs.gcs_heartbeat_t, wall - gcs.gcs_heartbeat_wall)
        inputs = self.guard.inputs(ap, t, hb, 0.0, self.hil.charge, data.silent_s("gps", t))
        notices = self.guard.step(ap, inputs)
        out += self._announce(notices, mode_before) if notices else []
        self._show_state()  # before the telemetry: the landed state goes with it
        if self.telemetry_on:
            out += gcs.telemetry(t)
        if ap.report is not None:
            rep, ap.report = ap.report, None
            for seq in rep.reached:
                out += self._item_done(seq) + gcs.item_reached(seq)
            if rep.finished or rep.current is not None:
                gcs.mission_complete = ap.manager.mission_finished  # type: ignore[union-attr]
                gcs.mission_started = ap.manager.mission_started  # type: ignore[union-attr]
                self._snap = None  # the item's action (a disarm) shows in what is sent now
                out += gcs.current_changed(ap.manager.current_seq)  # type: ignore[union-attr]
            for note in rep.notes:
                out += gcs.say(note)
                self.echo(note)
            if rep.mode_changed is not None:
                self._snap = None
                out += gcs.say(f"mode {rep.mode_changed.value}")
                self.echo(f"t={t:.2f} s mode {rep.mode_changed.value}")
        if act.step is not None:
            sup = act.step.supervision
            if self.record and ap.estimate is not None:
                self.log.rows.append(np.concatenate([
                    [ap.flight_step(t) * ap.ts], ap.estimate.vector, self.truth,
                    ap.last_reference.x, act.rotor_thrusts_n,  # type: ignore[union-attr]
                    [sup.law is Law.GEOMETRIC, sup.p, sup.psi],
                ]))  # fmt: skip
            for e in sup.events:
                out += gcs.event(e)
                self.log.events.append(e.as_dict())
                # one clock in this log: the autopilot's (sim time); the supervisor's own
                # (time into the reference, as STATUSTEXT and gcs replay say it) in brackets
                self.echo(f"t={t:.2f} s {e.kind} P={e.p:.3g} Psi={e.psi:.3f} "
                          f"law={e.law.value} ({e.reason}; flight t={e.t:.2f} s)")  # fmt: skip
        return self._logged(out)

    def _logged(self, out: Out) -> Out:
        """Put what goes to every ground station in the flight log, open while armed:
        opened at the arming (the parameters first), closed at the disarm."""
        logs, armed = self.flightlogs, self.ap.armed
        if armed and not self._log_armed:
            self._log_armed = True
            keep = self.store.preset.logs.logs_kept  # LOG_MAX_FILES
            logs.start(self.sim_time(), keep, param_values(self.store))
        if out and logs.recording:
            logs.write([m for dest, m in out if dest is GCS], self.sim_time())
        if self._log_armed and not armed:
            self._log_armed = False
            logs.stop()
        if logs.notes:
            for note in logs.notes:
                self.echo(note)
                out += self.gcs.say(note, M.MAV_SEVERITY_WARNING)
            logs.notes.clear()
        return out

    def close(self) -> None:
        """Close the flight log being written and any log transfer (the autopilot stops)."""
        self.flightlogs.stop()
        if self.gcs.logs is not None:
            self.gcs.logs.close()

    def _sensor_data(self, t: float) -> Out:
        """Say which of GPS, baro and mag were found stuck (or changing again) and which
        stopped (or resumed) reporting at sim time ``t``."""
        out: Out = []
        said: list[tuple[str, bool]] = []
        for kind, stuck, since, text in self.ap.estimator.stuck_news():
            self.hil.data.freeze(kind, stuck, since)
            said.append((text, stuck))
        for kind, lost in self.hil.data.update(t, self.store.preset.safety.data_loss_s):
            said.append((SensorData.text(kind, lost), lost))
        for text, lost in said:
            out += self.gcs.say(text, M.MAV_SEVERITY_CRITICAL if lost else M.MAV_SEVERITY_INFO)
            self.echo(f"t={t:.2f} s {text}")
            self.log.events.append({"t": t, "kind": "sensor_data", "text": text})
            self._snap = None
        return out

    def _item_done(self, seq: int) -> Out:
        """Carry out a mission item that acts when reached: DO_SET_ACTUATOR (reported in
        ACTUATOR_OUTPUT_STATUS), COMPONENT_ARM_DISARM (disarm only on the ground)."""
        items = self.gcs.missions.items
        if not 0 <= seq < len(items):
            return []
        it, ap = items[seq], self.ap
        text = None
        if it.command == DO_SET_ACTUATOR:
            why = self.gcs.actuators.set(it.params)
            text = f"item {seq}: actuators " + (f"refused: {why}" if why else "set")
        elif it.command == COMPONENT_ARM_DISARM and it.params[0] == 0.0 and ap.armed:
            on_ground = ap.manager is not None and (ap.manager.idle or ap.mode is Mode.STANDBY)
            if on_ground:
                ap.disarm()
                self._snap = None
            text = f"item {seq}: " + ("disarmed" if on_ground else "disarm refused in flight")
        if text is None:
            return []
        self.echo(f"t={self.sim_time():.2f} s {text}")
        return self.gcs.say(text)

    def _sensor_loss(self, wall: float) -> Out:
        """No HIL_SENSOR for the wall limit: say so once and run the failsafes."""
        self.sensors_lost = True
        ap, gcs = self.ap, self.gcs
        t_last = self.last_us * 1e-6
        loss_s = self.store.preset.safety.sensor_loss_s
        self.echo(f"sensor loss: no HIL_SENSOR for {loss_s:g} s after t={t_last:.2f} s")
        speed = self.speed if math.isfinite(self.speed) else 1.0
        silent = (wall - self._sensor_wall) * speed  # sim-equivalent seconds
        hb = gcs_silence(t_last, gcs.gcs_heartbeat_t, wall - gcs.gcs_heartbeat_wall)
        mode_before = ap.mode
        notices = self.guard.step(ap, self.guard.inputs(ap, t_last, hb, silent, self.hil.charge))
        self._snap = None
        return self._announce(notices, mode_before)

    def _show_state(self) -> None:
        """Armed, disarmed or a new mode since the last look, whatever changed it (a
        command, a step, a failsafe, a mission item): HEARTBEAT and the landed state
        go out now (:meth:`GcsLink.state_changed`), not at their next period."""
        shown = (self.ap.armed, self.ap.mode)
        if shown != self._shown:
            self._shown = shown
            self.gcs.state_changed()

    def _announce(self, notices: list[Notice], mode_before: Mode) -> Out:
        """Say, print and log what the safety layer did (and the mode it chose)."""
        out: Out = []
        ap = self.ap
        for n in notices:
            out += self.gcs.say(n.text, n.severity)
            self.echo(f"t={n.t:.2f} s {n.text}")
            self.log.events.append({"t": n.t, "kind": n.kind, "text": n.text,
                                    "mode": ap.mode.value})  # fmt: skip
        if notices and ap.mode is not mode_before:
            self._snap = None
            out += self.gcs.say(f"mode {ap.mode.value}")
            self.echo(f"t={notices[0].t:.2f} s mode {ap.mode.value}")
        return out

    def _supervision_of(self, act: Actuation, t: float) -> Supervision:
        ap = self.ap
        sup = act.step.supervision if act.step is not None else None
        # the supervisor's clock (as Autopilot.fly passes it): since arming, on the step grid
        t_flight = None
        if sup and ap.t_arm is not None:
            t_flight = t - ap.t_arm if ap.manager is not None else ap.flight_step(t) * ap.ts
        return Supervision(t, sup.p if sup else 0.0, sup.psi if sup else 0.0, t_flight)

    def _build_snapshot(self, act: Actuation, t: float) -> Snapshot:
        ap = self.ap
        est = ap.estimator
        sup = act.step.supervision if act.step is not None else None
        ref = ap.last_reference if sup else None
        values = self._supervision_of(act, t)
        hil = self.hil
        missing = hil.data.missing()
        return Snapshot(
            t=t, armed=ap.armed, flying=ap.armed,
            done=ap.flight_done, state=None if ap.estimate is None else ap.estimate.vector,
            aligned=est.aligned,
            p=values.p, psi=values.psi,
            law=sup.law if sup else ap.controller.supervisor.law,
            tier=int(sup.tier) if sup else 0, gps_fix=self._gps_fix(), satellites=hil.satellites,
            mode=ap.mode,
            reference=None if ref is None else ref.vector, t_flight=values.t_flight,
            energy_j=self.energy_j,
            battery=hil.battery, missing=missing,
            rotors=tuple((act.rotor_thrusts_n / hil.f_max).tolist()),
            checks_of=lambda: self._checks(t, missing),
        )  # fmt: skip

    def _checks(self, t: float, missing: tuple[str, ...]) -> Checks:
        """Estimator health, innovation ratios and pre-arm verdict at step time ``t`` [s],
        with the sensors ``missing`` then."""
        ap, est = self.ap, self.ap.estimator
        return Checks(
            est.healthy if est.aligned else False,
            {k: v.test_ratio for k, v in est.ekf.stats.items()},
            self.guard.prearm_ok(t, ap, self._sensors_up(), self._gps_fix(), self.gcs.missions,
                                 self.hil.charge, missing),
        )  # fmt: skip
