"""OFFBOARD and Go to from a MAVSDK script, as against PX4's SITL.

Start the vehicle on the ground first (real time, or faster)::

    gcs sitl --fly none
    python examples/offboard_figure_eight.py

It takes off, flies to a point with ``set_position_ned``, streams a figure
eight (position, velocity and acceleration at 20 Hz) fast enough that the
supervisor hands over to the geometric law (the switch events print as they
arrive), goes to a point with ``goto_location`` and lands. With
``gcs sitl --speed N`` pass ``--speed N`` here too: the figure is timed in
autopilot time (wall time x N).
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard import AccelerationNed, Offboard, PositionNedYaw, VelocityNedYaw
from mavsdk.plugins.telemetry import Telemetry

W = 0.75  # rad/s: north 6 sin(W s), east 4 sin(2 W s), up to 9 m/s^2 sideways


def wait(what: str, done: Callable[[], bool], timeout_s: float = 60.0) -> None:
    end = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() > end:
            raise SystemExit(f"gave up waiting for {what}")
        time.sleep(0.1)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", default="udpin://0.0.0.0:14540")
    ap.add_argument("--speed", type=float, default=1.0, help="the SITL's --speed")
    args = ap.parse_args()
    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    sdk.add_any_connection(args.connect)
    system = sdk.first_autopilot(30.0)
    if system is None:
        raise SystemExit(f"no autopilot on {args.connect}")
    action, offboard, telemetry = Action(system), Offboard(system), Telemetry(system)
    wait("armable", lambda: telemetry.health().is_armable)
    action.arm()
    action.takeoff()
    wait("in the air", lambda: telemetry.position().relative_altitude_m > 2.0)

    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
    offboard.start()  # one setpoint sent: OFFBOARD is accepted, MAVSDK streams it at 20 Hz
    wait("5 m up", lambda: telemetry.position().relative_altitude_m > 4.7)
    print("offboard: holding 5 m up; streaming the figure eight")

    def say(text: object, _user: object) -> None:  # the supervisor's events as they come
        line = str(getattr(text, "text", ""))
        if line.startswith(("switch", "warning")):
            print(f"  {line}")

    telemetry.subscribe_status_text(say)
    t0 = time.monotonic()
    while (s := (time.monotonic() - t0) * args.speed) < 2 * math.pi / W:
        pos = (6 * math.sin(W * s), 4 * math.sin(2 * W * s), -5.0)
        vel = (6 * W * math.cos(W * s), 8 * W * math.cos(2 * W * s), 0.0)
        acc = (-6 * W * W * math.sin(W * s), -16 * W * W * math.sin(2 * W * s), 0.0)
        offboard.set_position_velocity_acceleration_ned(
            PositionNedYaw(*pos, 0.0), VelocityNedYaw(*vel, 0.0), AccelerationNed(*acc)
        )
        time.sleep(0.02)

    offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
    wait(
        "back in the middle", lambda: abs(telemetry.position_velocity_ned().position.north_m) < 0.5
    )
    offboard.stop()  # HOLD

    home = telemetry.home()
    lat = home.latitude_deg + 10.0 / 111_120.0  # 10 m north
    action.goto_location(lat, home.longitude_deg, home.absolute_altitude_m + 5.0, 90.0)
    wait(
        "the Go to point",
        lambda: abs(telemetry.position_velocity_ned().position.north_m - 10) < 0.5,
    )
    print("go to: holding 10 m north, facing east")
    action.land()
    wait("landed", lambda: not telemetry.armed(), 120.0)
    print("landed and disarmed")


if __name__ == "__main__":
    main()
