"""``autopilot serve``: the flight controller as a process on MAVLink.

Sim link (default ``udpout:127.0.0.1:4560``, PX4's simulator port): it sends
a HEARTBEAT (1 Hz) so the vehicle learns its address, then answers every
HIL_SENSOR with the HIL_ACTUATOR_CONTROLS of the same ``time_usec``: the
autopilot's clock is the sensor time stamp (lockstep). A HIL_SENSOR repeated
with a time already answered (the vehicle re-requesting a lost reply) gets the
same answer again without another control step; an older one is ignored.
HIL_STATE_QUATERNION (truth) goes only to the flight log.

If no HIL_SENSOR arrives for FS_SENS_LOSS_T (sim seconds: wall seconds
times the ``--speed`` it was started with, at least ``MIN_LOSS_WALL_S`` of
wall time) it reports sensor loss once, runs the failsafes (the sensor-link
failsafe changes the mode the ground station sees) and keeps waiting (socket
timeouts, no busy loop); sensors returning are reported too. BATTERY_STATUS
from the vehicle feeds the low-battery failsafe and the GCS telemetry.

Safety (``autopilot.safety``): ARM is refused while a pre-arm check fails;
every step the failsafes run and the pre-flight auto-disarm counts; what
they do is said as STATUSTEXT, printed and logged as an event.

GCS links (``autopilot.link.gcs``): heartbeat, commands, parameters,
telemetry and switch events for every ground station.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.control.custom import LawChoice
from autopilot.core import Actuation, Autopilot, warm_up
from autopilot.estimation.estimator import Measurement
from autopilot.flight.manager import MissionStep
from autopilot.flight.modes import Mode
from autopilot.link.gcs import GcsLink, Snapshot
from autopilot.link.hil import gps_measurement, sensor_measurements
from autopilot.link.vehicle_signing import VehicleSigning
from autopilot.parameters import ParameterStore
from autopilot.safety.guard import Notice, SafetyGuard, gcs_silence
from autopilot.supervisor import Law, Variant
from mavcontract.energy import rotor_power_w
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.hil import (
    ARMED_FLAG,
    CUSTOM_MODE_FLAG,
    LOCKSTEP_FLAG,
    BatteryReading,
    battery_reading,
    decode_truth,
)
from mavcontract.presets import NOISE_PRESETS, Home, Preset
from mavcontract.trajectory import make_trajectory
from mavcontract.udp import Endpoint, mavlink

__all__ = ["AutopilotOptions", "HilAnswerer", "serve_autopilot"]

SYSTEM_ID = 1
COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
MIN_LOSS_WALL_S = 1.0  # a busy machine may pause the vehicle process this long
HEARTBEAT_S = 1.0
SPIN_S = 0.002  # at --speed max, poll this long for the next step before sleeping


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
    custom: dict[Law, str] = field(default_factory=dict)  # sides flown by a user's law
    system_id: int = SYSTEM_ID  # MAV_SYS_ID: SITL instance N flies as N + 1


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
    """The autopilot side of one lockstep step, without sockets.

    Collects HIL_GPS until the step's HIL_SENSOR arrives, then runs the
    autopilot core on all of them and builds the HIL_ACTUATOR_CONTROLS reply.
    ``autopilot serve`` feeds it from the wire; ``sim run --wire`` feeds it
    messages packed and decoded in process, so both take the same path.
    """

    def __init__(self, ap: Autopilot, home: Home, mav: Any) -> None:
        self.ap, self.home, self.mav = ap, home, mav
        self.f_max = ap.preset.vehicle.rotor_max_thrust_n
        self.pending: list[Measurement] = []
        self.last_fix = 0
        self.satellites = 0
        self.battery: BatteryReading | None = None
        self.last_gps_us = -1

    @property
    def charge(self) -> float | None:
        """The battery's charge fraction, None before the first BATTERY_STATUS."""
        return None if self.battery is None else self.battery.remaining

    def gps(self, msg: Any) -> None:
        """Queue a fix for the next step; one the vehicle re-sent (a resent step) is dropped."""
        if msg.time_usec <= self.last_gps_us:
            return
        self.last_gps_us = int(msg.time_usec)
        self.pending.append(gps_measurement(msg, self.home))
        self.last_fix, self.satellites = int(msg.fix_type), int(msg.satellites_visible)

    def sensor(self, msg: Any) -> tuple[Any, Actuation]:
        """The reply to a (new) HIL_SENSOR, and what the autopilot did."""
        t = msg.time_usec * 1e-6
        measurements = self.pending + sensor_measurements(msg, self.home)
        self.pending = []
        act = self.ap.on_sensors(t, measurements)
        controls = [0.0] * 16
        controls[0:4] = [float(f) / self.f_max for f in act.rotor_thrusts_n]
        mode = CUSTOM_MODE_FLAG | (ARMED_FLAG if act.armed else 0)
        reply = self.mav.hil_actuator_controls_encode(msg.time_usec, controls, mode, LOCKSTEP_FLAG)
        return reply, act


def _snapshot(
    ap: Autopilot, act: Actuation, t: float, answer: HilAnswerer, energy_j: float
) -> Snapshot:
    est = ap.estimator
    sup = act.step.supervision if act.step is not None else None
    ref = ap.last_reference if sup else None
    # the supervisor's clock (as Autopilot.fly passes it): since arming, on the step grid
    t_flight = None
    if sup and ap.t_arm is not None:
        t_flight = t - ap.t_arm if ap.manager is not None else ap.flight_step(t) * ap.ts
    return Snapshot(
        t=t, armed=act.armed, flying=ap.armed, done=ap.flight_done,
        state=None if ap.estimate is None else ap.estimate.vector, aligned=est.aligned,
        healthy=est.healthy if est.aligned else False,
        p=sup.p if sup else 0.0, psi=sup.psi if sup else 0.0,
        law=sup.law if sup else ap.controller.supervisor.law,
        tier=int(sup.tier) if sup else 0, gps_fix=answer.last_fix, satellites=answer.satellites,
        innovation={k: v.test_ratio for k, v in est.ekf.stats.items()}, mode=ap.mode,
        reference=None if ref is None else ref.vector, t_flight=t_flight, energy_j=energy_j,
    )  # fmt: skip


def _arm_requests(ap: Autopilot, gcs: GcsLink, t: float) -> None:
    """Carry out an ARM_DISARM the GCS link accepted."""
    if gcs.arm_request is None:
        return
    want, gcs.arm_request = gcs.arm_request, None
    if want and not ap.armed:
        if ap.arm(t):
            gcs.say("armed")
        else:
            gcs.say("arming refused: estimator not aligned", mavlink.MAV_SEVERITY_WARNING)
    elif not want and ap.armed:
        if gcs.force_disarm:
            ap.disarm()
            gcs.say("disarmed (forced)", mavlink.MAV_SEVERITY_WARNING)
        elif ap.mode is Mode.STANDBY:  # armed on the ground, motors idle
            ap.disarm()
            gcs.say("disarmed")
        else:
            gcs.say(
                "disarm refused in flight (force: param2 = 21196)", mavlink.MAV_SEVERITY_WARNING
            )


def _speed_requests(ap: Autopilot, gcs: GcsLink, t: float) -> None:
    """Carry out the DO_CHANGE_SPEED commands the GCS link accepted."""
    requests, gcs.speed_requests = gcs.speed_requests, []
    for speed in requests:
        reason = ap.change_speed(speed, t)
        text = f"speed {speed:g} m/s refused: {reason}" if reason else f"speed {speed:g} m/s"
        gcs.say(text, mavlink.MAV_SEVERITY_WARNING if reason else mavlink.MAV_SEVERITY_INFO)
        _say(f"t={t:.2f} s {text}")


def _mode_requests(ap: Autopilot, gcs: GcsLink, t: float, guard: SafetyGuard) -> None:
    """Carry out the mode changes the GCS link accepted (refusals as STATUSTEXT)."""
    requests, gcs.mode_requests = gcs.mode_requests, []
    for req, _ep in requests:
        reason = (guard.blocks(req) if ap.armed else None) or ap.request(req, t)
        if reason:
            gcs.say(f"{req.value} refused: {reason}", mavlink.MAV_SEVERITY_WARNING)
            _say(f"{req.value} refused: {reason}")
        else:
            gcs.say(f"mode {ap.mode.value}")
            _say(f"t={t:.2f} s mode {ap.mode.value}")


def mission_steps(items: list[Any], home: Home) -> list[MissionStep]:
    """Mission items (degE7, relative altitude) as local NED steps."""
    kinds = {22: "takeoff", 16: "waypoint", 19: "loiter", 21: "land", 20: "rtl", 178: "speed"}
    out = []
    for it in items:
        kind = kinds[it.command]
        if kind == "speed":
            out.append(MissionStep("speed", it.seq, None, float(it.params[1])))
        elif kind == "rtl":
            out.append(MissionStep("rtl", it.seq))
        else:
            ned = geodetic_to_ned(it.x * 1e-7, it.y * 1e-7, home.alt_m + it.z, home)
            accept = float(it.params[1]) if kind == "waypoint" else 0.0
            out.append(MissionStep(kind, it.seq, ned, float(it.params[0]), accept))
    return out


def _say(text: str) -> None:
    print(f"autopilot: {text}", flush=True)


def _announce(notices: list[Notice], ap: Autopilot, mode_before: Any, gcs: GcsLink,
              log: FlightLog) -> None:  # fmt: skip
    """Say, print and log what the safety layer did (and the mode it chose)."""
    for n in notices:
        gcs.say(n.text, n.severity)
        _say(f"t={n.t:.2f} s {n.text}")
        log.events.append({"t": n.t, "kind": n.kind, "text": n.text, "mode": ap.mode.value})
    if notices and ap.mode is not mode_before:
        gcs.say(f"mode {ap.mode.value}")
        _say(f"t={notices[0].t:.2f} s mode {ap.mode.value}")


def serve_autopilot(opts: AutopilotOptions, stop: Callable[[], bool] = lambda: False) -> int:
    """Run until stopped (signal or ``stop()``); returns the exit code."""
    preset = opts.preset
    traj = make_trajectory(opts.trajectory) if opts.trajectory else None
    warm_up(preset)
    ap = Autopilot(preset, opts.variant, traj, NOISE_PRESETS[opts.noise], auto_arm=traj is not None,
                   custom=opts.custom)  # fmt: skip
    sim = Endpoint(opts.sim, opts.system_id, COMPONENT_ID)
    answer = HilAnswerer(ap, opts.home, sim.mav)
    params_path = opts.state_dir / "params.json" if opts.state_dir else None
    store = ParameterStore(preset, opts.variant, params_path)
    for warning in store.warnings:
        _say(warning)
    applied = -1  # apply the stored values (and MIS_TAKEOFF_ALT) on the first pass
    mission_version = -1
    signing = VehicleSigning(opts.signing_key, opts.state_dir, _say, opts.signing_setup_link)
    mission_path = opts.state_dir / "mission.json" if opts.state_dir else None
    gcs = GcsLink(opts.gcs, store, opts.home, opts.system_id, COMPONENT_ID, signing,
                  mission_path)  # fmt: skip
    _say(signing.describe())
    log = FlightLog()
    guard = SafetyGuard(store)
    for note in store.warnings + gcs.missions.notes:
        _say(note)
        gcs.say(
            note, mavlink.MAV_SEVERITY_WARNING if "ignored" in note else mavlink.MAV_SEVERITY_INFO
        )
        log.events.append({"t": 0.0, "kind": "state", "text": note})
    speed = opts.speed if math.isfinite(opts.speed) else 20.0
    spin = SPIN_S if not math.isfinite(opts.speed) else 0.0
    last_us = -1
    last_reply: Any = None
    truth = np.full(13, np.nan)
    last_sensor = time.monotonic()
    sensors_lost = False
    snap: Snapshot | None = None

    def sensors_up() -> bool:
        return last_us >= 0 and not sensors_lost

    gcs.arm_check = lambda: guard.prearm(ap, sensors_up(), answer.last_fix, gcs.missions,
                                         answer.charge)  # fmt: skip
    next_heartbeat = 0.0
    energy_j, energy_arm = 0.0, None  # rotor energy [J] since the arming at t_arm
    what = f"flying {traj.name}" if traj else "waiting for a ground station (missions, modes)"
    label = LawChoice(opts.variant, opts.custom.get(Law.EULER), opts.custom.get(Law.GEOMETRIC))
    _say(f"{what} with law {label.label}, preset {preset.name}; "
         f"sim link {opts.sim}")  # fmt: skip
    try:
        while not stop():
            now = time.monotonic()
            if now >= next_heartbeat:
                mode = CUSTOM_MODE_FLAG | (ARMED_FLAG if ap.armed else 0)
                state = mavlink.MAV_STATE_ACTIVE if ap.armed else mavlink.MAV_STATE_STANDBY
                sim.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                       mode, 0, state)  # fmt: skip
                next_heartbeat = now + HEARTBEAT_S
            gcs.heartbeat()
            gcs.poll()
            if store.version != applied:
                ap.apply(store.preset, store.variant)
                if ap.manager is not None:
                    ap.manager.takeoff_alt_m = store.get("MIS_TAKEOFF_ALT")
                applied = store.version
            if gcs.missions.version != mission_version and ap.manager is not None:
                # before the mode requests: an upload and a mission start can come together
                mission_version = gcs.missions.version
                ap.manager.mission = mission_steps(gcs.missions.items, opts.home)
                gcs.mission_complete = False
            _arm_requests(ap, gcs, last_us * 1e-6)
            _mode_requests(ap, gcs, last_us * 1e-6, guard)
            _speed_requests(ap, gcs, last_us * 1e-6)
            loss_s = store.get("FS_SENS_LOSS_T")
            if not sensors_lost and now - last_sensor > max(loss_s / speed, MIN_LOSS_WALL_S) \
                    and last_us >= 0:  # fmt: skip
                sensors_lost = True
                t_last = last_us * 1e-6
                _say(f"sensor loss: no HIL_SENSOR for {loss_s:g} s after t={t_last:.2f} s")
                mode_before = ap.mode
                silent = (now - last_sensor) * speed
                hb = gcs_silence(t_last, gcs.gcs_heartbeat_t, now - gcs.gcs_heartbeat_wall)
                notices = guard.step(ap, guard.inputs(ap, t_last, hb, silent, answer.charge))
                _announce(notices, ap, mode_before, gcs, log)
                if snap is not None:  # the heartbeat shows the new mode at once
                    gcs.telemetry(dataclasses.replace(snap, mode=ap.mode, armed=ap.armed))
            for m in sim.recv(min(0.1, max(0.0, next_heartbeat - now)), spin):
                kind = m.get_type()
                if kind == "HIL_GPS":
                    answer.gps(m)
                elif kind == "HIL_STATE_QUATERNION":
                    truth = decode_truth(m, opts.home)
                elif kind == "BATTERY_STATUS":
                    answer.battery = battery_reading(m)
                elif kind == "HIL_SENSOR":
                    last_sensor = time.monotonic()
                    if sensors_lost:
                        sensors_lost = False
                        _say(f"sensors back at t={m.time_usec * 1e-6:.2f} s")
                    if m.time_usec == last_us and last_reply is not None:
                        sim.send(last_reply)  # a re-request: same answer
                        continue
                    if m.time_usec < last_us:
                        continue  # stale
                    last_us = m.time_usec
                    t = m.time_usec * 1e-6
                    last_reply, act = answer.sensor(m)
                    sim.send(last_reply)
                    if ap.t_arm != energy_arm:
                        energy_j, energy_arm = 0.0, ap.t_arm
                    if act.armed:
                        veh = ap.preset.vehicle
                        energy_j += float(rotor_power_w(act.rotor_thrusts_n, veh.yaw_coeff_m,
                                                        veh.k_f)) * ap.ts  # fmt: skip
                    mode_before = ap.mode
                    hb = gcs_silence(
                        t, gcs.gcs_heartbeat_t, time.monotonic() - gcs.gcs_heartbeat_wall
                    )
                    notices = guard.step(ap, guard.inputs(ap, t, hb, 0.0, answer.charge))
                    _announce(notices, ap, mode_before, gcs, log)
                    snap = _snapshot(ap, act, t, answer, energy_j)
                    snap.prearm_ok = guard.prearm_ok(
                        t, ap, sensors_up(), answer.last_fix, gcs.missions, answer.charge
                    )
                    snap.battery = answer.battery
                    gcs.telemetry(snap)
                    if ap.report is not None:
                        for seq in ap.report.reached:
                            gcs.item_reached(seq)
                        for note in ap.report.notes:
                            gcs.say(note)
                            _say(note)
                        if ap.report.mode_changed is not None:
                            gcs.say(f"mode {ap.report.mode_changed.value}")
                            _say(f"t={t:.2f} s mode {ap.report.mode_changed.value}")
                        ap.report = None
                    if act.step is not None and ap.estimate is not None:
                        k = ap.flight_step(t)
                        sup = act.step.supervision
                        log.rows.append(np.concatenate([
                            [k * ap.ts], ap.estimate.vector, truth, ap.last_reference.x,  # type: ignore[union-attr]
                            act.rotor_thrusts_n, [sup.law is Law.GEOMETRIC, sup.p, sup.psi],
                        ]))  # fmt: skip
                        for e in sup.events:
                            gcs.event(e)
                            log.events.append(e.as_dict())
                            _say(f"t={e.t:.2f} s {e.kind} P={e.p:.3g} Psi={e.psi:.3f} "
                                 f"law={e.law.value} ({e.reason})")  # fmt: skip
    finally:
        if opts.log_path is not None:
            log.save(opts.log_path)
        sim.close()
        gcs.close()
    return 0
