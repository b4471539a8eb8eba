"""The simulated vehicle's side of PX4's HIL lockstep, without sockets or clocks.

:class:`VehicleCore` is the whole per-step work of ``sim serve``: it takes
what the autopilot sends (:meth:`~VehicleCore.receive`) and the wall time
(:meth:`~VehicleCore.tick`), and returns the messages to send now; the
runner (:mod:`sim.serve`) only moves datagrams and waits on its socket
until :attr:`~VehicleCore.wake_at`. So its timing is tested with a fake
clock and no sockets.

Lockstep (the default), as PX4's simulators do it: the vehicle sends one
step of sensor data (HIL_GPS when due, HIL_SENSOR, HIL_STATE_QUATERNION at
10 Hz, BATTERY_STATUS at 1 Hz; one datagram) stamped with simulation time,
then waits for the HIL_ACTUATOR_CONTROLS of that ``time_usec`` before it
steps the physics. A slow autopilot is waited for, however slow:

- no reply after ``RESEND_S`` of sim time (at least ``MIN_RESEND_WALL_S``
  of wall time) -> the step's messages are sent again (UDP is lossy; the
  autopilot answers a repeated step with the same reply);
- no reply for ``STALL_SAY_S`` of wall time -> it says it is waiting, and
  says so again when the autopilot is back;
- no datagram at all from the autopilot for ``give_up_s`` of wall time
  (``--give-up``, default 10 s) -> the autopilot is gone: exit code 3.

There is no "fly on without the autopilot": in lockstep no simulated time
passes while the vehicle waits, so a paused autopilot loses nothing.
``--no-lockstep`` steps on the clock at ``--speed`` instead, with the last
command received (a finite speed only).

``--speed N`` paces simulation time at N x real time (``max``: as fast as
the autopilot answers); a vehicle that fell behind (waiting) does not race
to catch up by more than ``MAX_BEHIND_WALL_S``.

Failures a ground station injects (MAV_CMD_INJECT_FAILURE, relayed by the
autopilot as COMMAND_LONG and answered with COMMAND_ACK) are made here, in
the step's readings before they are packed and in the rotor commands
(:mod:`sim.failures`): a failed GPS sends no HIL_GPS, a stuck one the same
fix, a failed motor gives no thrust.

The battery (``sim.battery``) drains by the rotor power of every step; each
whole percent under ``BATTERY_SAY_BELOW`` is said with its time
(reaction-time figures).

It imports nothing from the autopilot: only the MAVLink contract
(:mod:`mavcontract`: HIL messages, presets), as a vehicle knows its
autopilot only through MAVLink.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from mavcontract.hil import (
    BARO_BITS,
    BATTERY_PERIOD_US,
    IMU_BITS,
    MAG_BITS,
    TRUTH_PERIOD_US,
    VEHICLE_COMPONENT_ID,
    battery_message,
    encode_gps,
    encode_sensor,
    encode_truth,
    rotor_thrusts_from_controls,
)
from mavcontract.presets import NOISE_PRESETS, Home, get_preset
from mavcontract.udp import mavlink
from sim.battery import Battery
from sim.failures import Failures
from sim.sensors import Reading
from sim.vehicle import Vehicle, hover_state
from sim.wind import wind_for
from sim.world import SimulatedVehicle

__all__ = ["COMPONENT_ID", "ServeOptions", "TruthLog", "VehicleCore", "sensor_messages"]

RESEND_S = 0.05  # sim seconds without the reply before the step is sent again
MIN_RESEND_WALL_S = 0.025  # ... but never more often than this (wall seconds)
STALL_SAY_S = 1.0  # wall seconds without the reply before saying the vehicle waits
MAX_BEHIND_WALL_S = 0.1  # pacing: how far behind the clock a vehicle may catch up
BATTERY_SAY_BELOW = 20  # percent
COMPONENT_ID = VEHICLE_COMPONENT_ID  # a free component id, not the autopilot's 1
_ENC = mavlink.MAVLink(None)  # builds messages (the runner packs them with the link's ids)
INJECT_FAILURE = mavlink.MAV_CMD_INJECT_FAILURE  # relayed by the autopilot (sim.failures)


@dataclass
class ServeOptions:
    """What ``sim serve`` is told on its command line."""

    connect: str = "udpin:127.0.0.1:4560"
    speed: float = 1.0  # math.inf = as fast as possible
    seed: int = 0
    scenario: str = "calm"
    home: Home = Home()
    start: np.ndarray | None = None  # 13-vector at release, or None: on the ground at home
    run_in_s: float = 0.0
    noise: str = "mems"
    duration_s: float = math.inf
    give_up_s: float = 10.0  # wall seconds without any datagram from the autopilot
    log_path: Path | None = None
    lockstep: bool = True
    battery_wh: float | None = None  # None: the preset's capacity
    cpu: int | None = None  # run on this CPU once the kernels are loaded (None: the OS's choice)


class TruthLog:
    """Per-step truth log: t, state(13), rotor thrusts(4), armed; written as .npz."""

    def __init__(self) -> None:
        self.rows: list[list[float]] = []

    def add(self, t: float, state: np.ndarray, rotors: np.ndarray, armed: bool) -> None:
        self.rows.append([t, *state.tolist(), *rotors.tolist(), 1.0 if armed else 0.0])

    def save(self, path: Path) -> None:
        data = np.array(self.rows) if self.rows else np.zeros((0, 19))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, log=data)
        tmp.replace(path)


def sensor_messages(readings: list[Reading], truth: np.ndarray, t_us: int, home: Home) -> list[Any]:
    """HIL_GPS (if any), HIL_SENSOR, and every ``TRUTH_PERIOD_US`` HIL_STATE_QUATERNION
    (truth for logs only: its geodesy costs ~0.2 ms)."""
    out = []
    acc = gyro = mag = np.zeros(3)
    alt_agl = 0.0
    bits = 0
    for r in readings:
        if r.kind == "imu":
            acc, gyro = r.z[0:3], r.z[3:6]
            bits |= IMU_BITS
        elif r.kind == "mag":
            mag = r.z
            bits |= MAG_BITS
        elif r.kind == "baro":
            alt_agl = float(r.z[0])
            bits |= BARO_BITS
        elif r.kind == "gps":
            out.append(encode_gps(int(round(r.t * 1e6)), r.fix_type, r.z[0:3], r.z[3:6],
                                  r.satellites, home))  # fmt: skip
    out.append(encode_sensor(t_us, acc, gyro, mag, home.alt_m + alt_agl, bits))
    if t_us % TRUTH_PERIOD_US == 0:
        out.append(encode_truth(t_us, truth, home))
    return out


def warm_up(airframe: Any) -> None:
    """Compile (or load) the vehicle's kernels before the first step waits on them."""
    v = Vehicle(airframe, hover_state(np.array([0.0, 0.0, -5.0])))
    v.step(np.full(4, 5.0), 0.01, np.zeros(3))
    v.specific_force(np.zeros(3))


class VehicleCore:
    """Physics, sensors, battery and the lockstep timing of one simulated vehicle.

    Parameters
    ----------
    opts : ServeOptions

    The messages it returns are :mod:`mavcontract.frames` messages; the runner
    packs and sends them.

    After each call, :attr:`lines` holds what to say (taken by the runner),
    :attr:`exit_code` is set once the vehicle is done (0: ``duration_s``
    flown; 3: the autopilot is gone), and :attr:`wake_at` is the wall time
    [s, same clock as ``now``] at which :meth:`tick` has something to do.
    """

    def __init__(self, opts: ServeOptions) -> None:
        preset = get_preset("paper")  # the airframe (Table 5) and the step
        self.opts = opts
        self.ts = preset.sim.ts_s
        self.step_us = int(round(self.ts * 1e6))
        self.substeps = preset.sim.substeps
        self.cells = preset.battery.cells
        self.f_max = preset.vehicle.rotor_max_thrust_n
        start = opts.start if opts.start is not None else hover_state()
        self.world = SimulatedVehicle(
            preset.vehicle, start, NOISE_PRESETS[opts.noise],
            np.random.default_rng([opts.seed, 1]), opts.run_in_s, wind_for(opts.scenario),
        )  # fmt: skip
        self.battery = Battery(preset.battery, opts.battery_wh)
        self.failures = Failures()
        warm_up(preset.vehicle)
        self.log = TruthLog()
        self.lines: list[str] = []
        self.exit_code: int | None = None
        self.step = 0
        self.rotors = np.zeros(4)
        self.armed = False
        self._said_pct = BATTERY_SAY_BELOW
        self._pace_s = self.ts / opts.speed if math.isfinite(opts.speed) else 0.0
        speed = opts.speed if math.isfinite(opts.speed) else math.inf
        self._resend_s = max(RESEND_S / speed, MIN_RESEND_WALL_S)
        self._started_at: float | None = None  # wall time of the first step
        self._due = math.inf  # wall time the next step is due (not waiting)
        self._waiting = False  # a step was sent, its reply is not in (lockstep)
        self._stalled = False  # said that it waits
        self._msgs: list[Any] = []  # the step's messages, for a resend
        self._truth = np.zeros(13)
        self._sent_at = self._resend_at = self._heard = 0.0

    @property
    def t_s(self) -> float:
        """Simulation time [s] of the current step."""
        return self.step * self.ts

    @property
    def started(self) -> bool:
        return self._started_at is not None

    @property
    def wake_at(self) -> float:
        if self.exit_code is not None:
            return -math.inf
        if not self.started:
            return math.inf  # the autopilot talks first
        gone = max(self._heard, self._sent_at) + self.opts.give_up_s
        if self._waiting:
            stall = math.inf if self._stalled else self._sent_at + STALL_SAY_S
            return min(self._resend_at, stall, gone)
        return self._due if self.opts.lockstep else min(self._due, gone)

    # -- events ----------------------------------------------------------------------------
    def receive(self, msg: Any, now: float) -> list[Any]:
        """A message from the autopilot at wall time ``now``; the messages to send."""
        self._heard = now
        if not self.started:  # its first word: the runner now knows where to send
            self._started_at = self._due = now
            return self.tick(now)
        if msg.get_type() != "HIL_ACTUATOR_CONTROLS" or self.exit_code is not None:
            return self._command(msg) if msg.get_type() == "COMMAND_LONG" else []
        if self.opts.lockstep and not (self._waiting and msg.time_usec == self.step * self.step_us):
            return []  # a stale or repeated reply
        self.rotors = self.failures.rotors(rotor_thrusts_from_controls(msg.controls, self.f_max))
        self.armed = bool(msg.mode & 128)
        if not self.opts.lockstep:
            return []
        self._waiting = False
        if self._stalled:
            self._stalled = False
            self.lines.append(f"autopilot back at t={self.t_s:.2f} s: lockstep resumed")
        self._advance(now)
        return self.tick(now)

    def tick(self, now: float) -> list[Any]:
        """Wall time ``now`` has come; the messages to send (a step due, a resend)."""
        if self.exit_code is not None or not self.started:
            return []
        if now - max(self._heard, self._sent_at) > self.opts.give_up_s:
            self.lines.append(f"no word from the autopilot for {self.opts.give_up_s:g} s (wall "
                              f"time) at t={self.t_s:.2f} s: it is gone, giving up")  # fmt: skip
            self.exit_code = 3
            return []
        if self._waiting:
            if not self._stalled and now - self._sent_at >= STALL_SAY_S:
                self._stalled = True
                t = self.t_s
                self.lines.append(f"no actuator reply for {STALL_SAY_S:g} s at t={t:.2f} s: "
                                  "lockstep waits for the autopilot, resending")  # fmt: skip
            if now < self._resend_at:
                return []
            self._resend_at = now + self._resend_s
            return self._msgs
        if now < self._due:
            return []
        if self.t_s >= self.opts.duration_s:
            wall = max(now - (self._started_at or now), 1e-9)
            self.lines.append(f"done at t={self.t_s:.2f} s ({self.t_s / wall:.1f}x real time "
                              f"over {wall:.2f} s)")  # fmt: skip
            self.exit_code = 0
            return []
        self._msgs = self._sensors()
        self._sent_at = now
        if self.opts.lockstep:
            self._waiting = True
            self._resend_at = now + self._resend_s
        else:
            self._advance(now)
        return self._msgs

    # -- the step ----------------------------------------------------------------------------
    def _sensors(self) -> list[Any]:
        t, t_us = self.t_s, self.step * self.step_us
        self._truth = self.world.truth(t).copy()
        readings = self.world.sense(t)
        if self.failures.active:
            readings = self.failures.readings(readings)
        msgs = sensor_messages(readings, self._truth, t_us, self.opts.home)
        if t_us % BATTERY_PERIOD_US == 0:
            b = self.battery
            msgs.append(battery_message(b.remaining, b.voltage_v, b.current_a,
                                        self.cells, b.used_j))  # fmt: skip
        return msgs

    def _command(self, msg: Any) -> list[Any]:
        """A COMMAND_LONG for the vehicle: MAV_CMD_INJECT_FAILURE (:mod:`sim.failures`)
        is applied from the next step on and answered with COMMAND_ACK; others are ignored."""
        if msg.command != INJECT_FAILURE or msg.target_component not in (0, COMPONENT_ID):
            return []
        result, text = self.failures.command(msg.param1, msg.param2, msg.param3)
        done = "injected" if result == mavlink.MAV_RESULT_ACCEPTED else f"refused ({result})"
        self.lines.append(f"t={self.t_s:.2f} s failure {done}: {text}")
        return [_ENC.command_ack_encode(INJECT_FAILURE, result, 0, 0, msg.get_srcSystem(),
                                        msg.get_srcComponent())]  # fmt: skip

    def _advance(self, now: float) -> None:
        """Step the physics by one step with the last command; schedule the next step."""
        t, world = self.t_s, self.world
        self.log.add(t, self._truth, world.vehicle.rotor_thrusts.copy(), self.armed)
        world.actuate(t, self.armed, self.rotors, self.ts, self.substeps)
        self.battery.drain(world.vehicle.rotor_thrusts, self.ts, self.armed)
        pct = int(math.floor(self.battery.remaining * 100.0))
        if pct < self._said_pct:
            self._said_pct = pct
            self.lines.append(f"battery {pct} % at t={t + self.ts:.2f} s")
        self.step += 1
        self._due = max(self._due + self._pace_s, now - MAX_BEHIND_WALL_S)
