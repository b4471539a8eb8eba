"""``sim serve``: the simulated vehicle as a process that speaks PX4's HIL messages.

Lockstep (the default): the vehicle sends one step of sensor data (HIL_GPS
when due, HIL_SENSOR, HIL_STATE_QUATERNION at 10 Hz; one datagram) stamped
with simulation time,
then waits for the HIL_ACTUATOR_CONTROLS of that ``time_usec`` before it
steps the physics. ``--speed N`` paces simulation time at N x real time
(``max``: as fast as the autopilot answers). All timeouts are simulation
seconds, turned into wall time by the speed (``max`` counts as 20x for them):

- no reply after ``RESEND_S`` (at least 25 ms of wall time) -> the step's
  messages are sent again (logged);
- no reply for ``HOLD_S`` = 1 s (at least 0.25 s of wall time) -> the
  vehicle holds the last command and
  flies on without lockstep, paced at the speed (1x for ``max``), and says
  so; a reply resumes lockstep;
- no reply for ``--give-up`` s -> the process exits with code 3.

The battery (``sim.battery``) drains by the rotor power of every step and is
sent as BATTERY_STATUS every ``BATTERY_PERIOD_US``; each whole percent under
``BATTERY_SAY_BELOW`` is printed with its time (reaction-time figures).

It imports nothing from the autopilot: only the MAVLink contract
(:mod:`mavcontract`: transport, HIL messages, presets), as a vehicle knows
its autopilot only through MAVLink.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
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
    battery_message,
    encode_gps,
    encode_sensor,
    encode_truth,
    rotor_thrusts_from_controls,
)
from mavcontract.presets import NOISE_PRESETS, Home, get_preset
from mavcontract.process import install_signal_stop
from mavcontract.udp import Endpoint
from sim.battery import Battery
from sim.sensors import Reading
from sim.vehicle import Vehicle, hover_state
from sim.wind import wind_for
from sim.world import SimulatedVehicle

__all__ = ["ServeOptions", "sensor_messages", "serve"]

RESEND_S = 0.05
HOLD_S = 1.0
MAX_SPEED_FOR_TIMEOUTS = 20.0
# Wall-clock floors: a busy machine may pause a process for a few ms; resending
# or holding for that would only add noise.
MIN_RESEND_WALL_S = 0.025
MIN_HOLD_WALL_S = 0.25
SPIN_S = 0.002  # at --speed max, poll this long for the reply before sleeping
BATTERY_SAY_BELOW = 20  # percent
SYSTEM_ID = 1
COMPONENT_ID = 51  # MAV_COMP_ID_SIM? no such id: a free one, not the autopilot's 1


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
    give_up_s: float = 10.0
    log_path: Path | None = None
    lockstep: bool = True
    battery_wh: float | None = None  # None: the preset's capacity


class _Log:
    """Per-step truth log: t, state(13), rotor thrusts(4), armed; written as .npz at exit."""

    def __init__(self) -> None:
        self.rows: list[np.ndarray] = []

    def add(self, t: float, state: np.ndarray, rotors: np.ndarray, armed: bool) -> None:
        self.rows.append(np.concatenate([[t], state, rotors, [1.0 if armed else 0.0]]))

    def save(self, path: Path) -> None:
        data = np.array(self.rows) if self.rows else np.zeros((0, 19))
        tmp = path.with_name(path.name + ".tmp.npz")
        np.savez(tmp, log=data)
        tmp.replace(path)


def _say(text: str) -> None:
    print(f"sim: {text}", flush=True)


def sensor_messages(
    mav: Any, readings: list[Reading], truth: np.ndarray, t_us: int, home: Home
) -> list[Any]:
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
            out.append(encode_gps(mav, int(round(r.t * 1e6)), r.fix_type, r.z[0:3], r.z[3:6],
                                  r.satellites, home))  # fmt: skip
    out.append(encode_sensor(mav, t_us, acc, gyro, mag, home.alt_m + alt_agl, bits))
    if t_us % TRUTH_PERIOD_US == 0:
        out.append(encode_truth(mav, t_us, truth, home))
    return out


def _warm_up(airframe: Any) -> None:
    """Compile (or load) the vehicle's kernels before the first step waits on them."""
    v = Vehicle(airframe, hover_state(np.array([0.0, 0.0, -5.0])))
    v.step(np.full(4, 5.0), 0.01, np.zeros(3))
    v.specific_force(np.zeros(3))


def serve(opts: ServeOptions, stop: Callable[[], bool] = lambda: False) -> int:
    """Run the vehicle until ``duration_s`` of simulation time, loss, or a signal.

    Returns the process exit code: 0 done, 3 autopilot lost for ``give_up_s``.
    """
    preset = get_preset("paper")  # the airframe (Table 5) and the step
    ts = preset.sim.ts_s
    start = opts.start if opts.start is not None else hover_state()
    world = SimulatedVehicle(
        preset.vehicle, start, NOISE_PRESETS[opts.noise],
        np.random.default_rng([opts.seed, 1]), opts.run_in_s, wind_for(opts.scenario),
    )  # fmt: skip
    f_max = preset.vehicle.rotor_max_thrust_n
    battery = Battery(preset.battery, opts.battery_wh)
    said_pct = BATTERY_SAY_BELOW
    _warm_up(preset.vehicle)
    link = Endpoint(opts.connect, SYSTEM_ID, COMPONENT_ID)
    log = _Log()
    timeout_speed = opts.speed if math.isfinite(opts.speed) else MAX_SPEED_FOR_TIMEOUTS
    resend_wall = max(RESEND_S / timeout_speed, MIN_RESEND_WALL_S)
    hold_wall = max(HOLD_S / timeout_speed, MIN_HOLD_WALL_S)
    give_up_wall = max(opts.give_up_s / timeout_speed, hold_wall + MIN_HOLD_WALL_S)
    hold_pace = opts.speed if math.isfinite(opts.speed) else 1.0
    spin = SPIN_S if not math.isfinite(opts.speed) else 0.0
    speed_text = "max" if not math.isfinite(opts.speed) else f"{opts.speed:g}"
    host, port = link.local_address
    _say(f"vehicle on {link.kind}:{host}:{port}, scenario {opts.scenario}, seed {opts.seed}, "
         f"speed {speed_text}; waiting for the autopilot")  # fmt: skip

    # The autopilot talks first (heartbeat), so a udpin vehicle learns where to send.
    while link.peer is None:
        if stop():
            return 0
        link.recv(0.5)

    rotors = np.zeros(4)
    armed = False
    holding = False
    code = 0
    step = 0
    wall0 = time.monotonic()
    last_reply = wall0
    paced_at, step0 = opts.speed, 0
    loop_start = time.monotonic()
    try:
        while step * ts < opts.duration_s and not stop():
            t = step * ts
            t_us = step * int(round(ts * 1e6))
            truth = world.truth(t).copy()
            msgs = sensor_messages(link.mav, world.sense(t), truth, t_us, opts.home)
            if t_us % BATTERY_PERIOD_US == 0:
                msgs.append(battery_message(link.mav, battery.remaining, battery.voltage_v,
                                            battery.current_a, preset.battery.cells,
                                            battery.used_j))  # fmt: skip
            link.send_many(msgs)
            got = False
            if not holding:
                # In lockstep no simulation time passes between replies except
                # while we wait for this one: our own work (a JIT compile, a
                # busy machine) must not count as the autopilot's silence.
                last_reply = max(last_reply, time.monotonic())
            deadline = time.monotonic() + (resend_wall if opts.lockstep and not holding else 0.0)
            while True:
                now = time.monotonic()
                for m in link.recv(max(0.0, deadline - now), spin):
                    if m.get_type() != "HIL_ACTUATOR_CONTROLS":
                        continue
                    if m.time_usec == t_us or holding:
                        rotors = rotor_thrusts_from_controls(m.controls, f_max)
                        armed = bool(m.mode & 128)
                        got = True
                        last_reply = time.monotonic()
                if got or not opts.lockstep:
                    break
                now = time.monotonic()
                if holding:
                    break
                if now - last_reply > give_up_wall:
                    _say(f"autopilot lost for {opts.give_up_s:g} s (sim time): giving up")
                    return 3
                if now - last_reply > hold_wall:
                    holding = True
                    _say(f"no actuator reply for {HOLD_S:g} s at t={t:.2f} s: holding the "
                         "last command, flying on without lockstep")  # fmt: skip
                    break
                if now >= deadline:
                    _say(f"no actuator reply for t={t:.2f} s: sending the step again")
                    link.send_many(msgs)
                    deadline = now + resend_wall
            if holding and got:
                holding = False
                _say(f"autopilot back at t={t:.2f} s: lockstep resumed")
            if holding and time.monotonic() - last_reply > give_up_wall:
                _say(f"autopilot lost for {opts.give_up_s:g} s (sim time): giving up")
                return 3
            log.add(t, truth, world.vehicle.rotor_thrusts.copy(), armed)
            world.actuate(t, armed, rotors, ts, preset.sim.substeps)
            battery.drain(world.vehicle.rotor_thrusts, ts, armed)
            pct = int(math.floor(battery.remaining * 100.0))
            if pct < said_pct:
                said_pct = pct
                _say(f"battery {pct} % at t={t + ts:.2f} s")
            step += 1
            pace = hold_pace if holding else opts.speed
            if pace != paced_at:  # the pace changed: measure it from here
                paced_at, wall0, step0 = pace, time.monotonic(), step
            if math.isfinite(pace):
                ahead = wall0 + (step - step0) * ts / pace - time.monotonic()
                if ahead > 0:
                    time.sleep(ahead)
    finally:
        if opts.log_path is not None:
            log.save(opts.log_path)
        link.close()
    wall = time.monotonic() - loop_start
    _say(f"done at t={step * ts:.2f} s ({step * ts / wall:.1f}x real time over {wall:.2f} s)")
    return code


if __name__ == "__main__":  # pragma: no cover
    sys.exit(serve(ServeOptions(), install_signal_stop()))
