"""OFFBOARD and Go to on the SITL, as a MAVSDK script and a pymavlink one use them.

One SITL for the module (lockstep at ``SPEED`` x real time), two ground links:
MAVSDK (offboard, action) on one, pymavlink on the other, which also reads
the autopilot's clock (``time_boot_ms``) so every wait is in autopilot time.
The tests run in order on the one flight: armed on the ground, OFFBOARD
refused with no stream (PX4's TEMPORARILY_REJECTED); MAVSDK ``set_position_ned``
(taking off in OFFBOARD),
``set_velocity_ned``, ``set_position_velocity_ned`` each flown to what was
asked; a figure eight streamed fast enough for the supervisor to switch
laws (a switch event arrives); the offboard-loss failsafe when a pymavlink
stream stops; Go to by MAVSDK ``goto_location`` and by a pymavlink
COMMAND_INT.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pytest
from pymavlink import mavutil

from gcs.sitl import Sitl, SitlConfig
from mavcontract.geodesy import ned_to_geodetic
from mavcontract.modes import MODES, decode_custom_mode
from mavcontract.presets import Home
from mavcontract.streams import parse_event

mavsdk = pytest.importorskip("mavsdk")
from mavsdk.plugins.action import Action  # noqa: E402
from mavsdk.plugins.offboard import (  # noqa: E402
    AccelerationNed,
    Offboard,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.plugins.telemetry import Telemetry  # noqa: E402

M = mavutil.mavlink
SPEED = 6.0  # lockstep speed-up: MAVSDK's 20 Hz (wall) is 3.3 Hz of autopilot time
HOME = Home()
MAVSDK_LOSS_S = 6.0  # COM_OF_LOSS_T [s] while MAVSDK streams: 1 s of wall time (the fixture)
WALL_LIMIT_S = 120.0  # a wall-clock backstop only; the waits themselves are in sim time


@dataclass
class Ground:
    """The pymavlink side: the autopilot's clock and the latest of each message."""

    conn: Any
    t: float = 0.0  # autopilot time [s] of the latest time-stamped message
    last: dict[str, Any] = field(default_factory=dict)
    texts: list[str] = field(default_factory=list)

    def pump(self, block_s: float = 0.05) -> None:
        """Read everything waiting (at least one message, up to ``block_s`` wall)."""
        m = self.conn.recv_match(blocking=True, timeout=block_s)
        while m is not None:
            kind = m.get_type()
            self.last[kind] = m
            if hasattr(m, "time_boot_ms") and kind != "NAMED_VALUE_FLOAT":
                self.t = max(self.t, m.time_boot_ms * 1e-3)
            if kind == "STATUSTEXT":
                self.texts.append(m.text)
            m = self.conn.recv_match(blocking=False)

    def wait(self, pred: Callable[[], bool], sim_s: float, what: str) -> float:
        """Pump until ``pred()``; fail after ``sim_s`` of autopilot time. The time it held."""
        t0, wall0 = self.t, time.monotonic()
        while True:
            self.pump()
            if pred():
                return self.t
            assert self.t - t0 < sim_s, f"{what}: not within {sim_s} s of autopilot time"
            assert time.monotonic() - wall0 < WALL_LIMIT_S, f"{what}: the SITL stalled"

    def position(self) -> tuple[float, float, float]:
        p = self.last["LOCAL_POSITION_NED"]
        return float(p.x), float(p.y), float(p.z)

    def velocity(self) -> tuple[float, float, float]:
        p = self.last["LOCAL_POSITION_NED"]
        return float(p.vx), float(p.vy), float(p.vz)

    def mode(self) -> tuple[int, int]:
        return decode_custom_mode(int(self.last["HEARTBEAT"].custom_mode))

    def command(self, cmd: int, *params: float, frame: int | None = None,
                xyz: tuple[int, int, float] | None = None) -> int:  # fmt: skip
        """COMMAND_LONG (or COMMAND_INT with ``frame``); its COMMAND_ACK result."""
        self.last.pop("COMMAND_ACK", None)
        p = list(params) + [0.0] * (7 - len(params))
        if frame is None:
            self.conn.mav.command_long_send(1, 1, cmd, 0, *p)
        else:
            x, y, z = xyz if xyz is not None else (0, 0, 0.0)
            self.conn.mav.command_int_send(1, 1, frame, cmd, 0, 0, *p[:4], x, y, z)
        self.wait(lambda: "COMMAND_ACK" in self.last and self.last["COMMAND_ACK"].command == cmd,
                  5.0 * SPEED, f"ack of {cmd}")  # fmt: skip
        return int(self.last["COMMAND_ACK"].result)

    def set_param(self, name: str, value: float) -> None:
        """PARAM_SET, and wait for the PARAM_VALUE that confirms it."""
        self.last.pop("PARAM_VALUE", None)
        self.conn.mav.param_set_send(1, 1, name.encode(), value, M.MAV_PARAM_TYPE_REAL32)
        self.wait(lambda: "PARAM_VALUE" in self.last and self.last["PARAM_VALUE"].param_id == name
                  and self.last["PARAM_VALUE"].param_value == pytest.approx(value),
                  5.0 * SPEED, f"{name} = {value}")  # fmt: skip

    def near(self, target: tuple[float, float, float], tol_m: float) -> bool:
        if "LOCAL_POSITION_NED" not in self.last:
            return False
        return math.dist(self.position(), target) < tol_m

    def hold_near(self, target: tuple[float, float, float], tol_m: float, sim_s: float,
                  hold_s: float, what: str) -> None:  # fmt: skip
        """Reach ``target`` [m, NED] and slow down there (under 0.3 m/s) within ``sim_s``,
        then stay within 1.5 ``tol_m`` for ``hold_s``."""
        self.wait(lambda: self.near(target, tol_m) and math.hypot(*self.velocity()) < 0.3,
                  sim_s, f"{what}: reach {target}")  # fmt: skip
        t_in = self.t
        while self.t - t_in < hold_s:
            self.pump()
            # the estimate wanders with the GPS noise; the paper's Euler PD has no integrator
            assert self.near(target, 1.5 * tol_m), f"{what}: left {target}: {self.position()}"


@dataclass
class Rig:
    ground: Ground
    offboard: Any
    action: Any
    telemetry: Any


@pytest.fixture(scope="module")
def rig(free_udp_port: Callable[[], int]) -> Iterator[Rig]:
    sdk_port, mav_port = free_udp_port(), free_udp_port()
    links = [f"udpout:127.0.0.1:{sdk_port}", f"udpout:127.0.0.1:{mav_port}"]
    cfg = SitlConfig(fly="none", speed=str(SPEED), gcs=links)
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{mav_port}", source_system=250)
    with Sitl(cfg):
        ground = Ground(conn)
        assert conn.wait_heartbeat(timeout=60) is not None
        # 10 Hz of the local position (autopilot time), for the waits below
        ground.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 1e5)
        # MAVSDK paces its stream in wall time: on a busy machine at SPEED x a pause of a
        # quarter second is a second of autopilot time, so its tests allow more
        ground.set_param("COM_OF_LOSS_T", MAVSDK_LOSS_S)
        sdk = mavsdk.Mavsdk(
            mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
        )
        sdk.add_any_connection(f"udpin://127.0.0.1:{sdk_port}")
        system = sdk.first_autopilot(30.0)
        assert system is not None
        yield Rig(ground, Offboard(system), Action(system), Telemetry(system))
    conn.close()


def test_offboard_refused_without_a_stream(rig: Rig) -> None:
    g = rig.ground
    g.wait(lambda: rig.telemetry.health().is_armable, 60.0, "armable")
    rig.action.arm()  # on the ground: OFFBOARD is taken there too, and the setpoints take off
    g.wait(lambda: bool(g.last["HEARTBEAT"].base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED),
           2.0 * SPEED, "armed")  # fmt: skip
    # no setpoint yet: PX4 refuses OFFBOARD (TEMPORARILY_REJECTED) and says why
    result = g.command(M.MAV_CMD_DO_SET_MODE, 1, *MODES["OFFBOARD"])
    assert result == M.MAV_RESULT_TEMPORARILY_REJECTED
    assert any("no offboard setpoints" in t for t in g.texts)
    # one setpoint, then more than half a second (2 Hz) of silence: refused again
    g.conn.mav.set_position_target_local_ned_send(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000,
                                                  0, 0, -2.5, 0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip
    t_sent = g.t
    g.wait(lambda: g.t - t_sent > 0.8, 5.0, "time passing")
    assert g.command(M.MAV_CMD_DO_SET_MODE, 1, *MODES["OFFBOARD"]) == (
        M.MAV_RESULT_TEMPORARILY_REJECTED
    )
    assert g.mode() == MODES["LOITER"]  # still on the ground: HOLD (AUTO.LOITER)


def test_set_position_ned(rig: Rig) -> None:
    """From the ground, as MAVSDK's example: one setpoint, start, and it takes off."""
    g = rig.ground
    rig.offboard.set_position_ned(PositionNedYaw(north_m=4.0, east_m=3.0, down_m=-5.0, yaw_deg=0.0))
    rig.offboard.start()
    g.wait(lambda: g.mode() == MODES["OFFBOARD"], 2.0 * SPEED, "heartbeat in OFFBOARD")  # 1 Hz
    g.hold_near((4.0, 3.0, -5.0), 0.3, 20.0, 3.0, "set_position_ned")


def test_set_velocity_ned(rig: Rig) -> None:
    g = rig.ground
    rig.offboard.set_velocity_ned(VelocityNedYaw(north_m_s=0.0, east_m_s=-2.0, down_m_s=0.0,
                                                 yaw_deg=0.0))  # fmt: skip
    g.wait(lambda: abs(g.velocity()[1] + 2.0) < 0.2, 10.0, "2 m/s west")
    t0, (_, e0, d0) = g.t, g.position()
    while g.t - t0 < 3.0:
        g.pump()
        vn, ve, vd = g.velocity()
        assert abs(ve + 2.0) < 0.3 and abs(vn) < 0.3 and abs(vd) < 0.3, g.velocity()
    _, e1, d1 = g.position()
    assert (e1 - e0) / (g.t - t0) == pytest.approx(-2.0, abs=0.2)  # flown, not only reported
    assert abs(d1 - d0) < 0.3
    rig.offboard.set_velocity_ned(VelocityNedYaw(north_m_s=0.0, east_m_s=0.0, down_m_s=0.0,
                                                 yaw_deg=0.0))  # fmt: skip
    g.wait(lambda: math.hypot(*g.velocity()) < 0.15, 10.0, "stopped")
    here = g.position()
    g.hold_near(here, 0.3, 1.0, 2.0, "zero velocity holds")


def test_set_position_velocity_ned(rig: Rig) -> None:
    g = rig.ground
    rig.offboard.set_position_velocity_ned(
        PositionNedYaw(north_m=0.0, east_m=0.0, down_m=-4.0, yaw_deg=90.0),
        VelocityNedYaw(north_m_s=0.0, east_m_s=0.0, down_m_s=0.0, yaw_deg=90.0),
    )
    g.wait(lambda: abs(g.last["ATTITUDE"].yaw - math.pi / 2) < 0.05, 10.0, "heading east")
    g.hold_near((0.0, 0.0, -4.0), 0.3, 20.0, 2.0, "set_position_velocity_ned")
    assert abs(g.last["ATTITUDE"].yaw - math.pi / 2) < 0.05


Vec = tuple[float, float, float]


RAMP_S = 3.0  # the figure's pace grows from 0 to 1 over this long [s of autopilot time]


def _figure_eight(tau: float) -> tuple[Vec, Vec, Vec]:
    """A figure eight at 5 m: NED position, velocity, acceleration at ``tau`` [s] of
    streaming. Path north 6 sin(w s), east 4 sin(2 w s), w = 0.75 rad/s (up to 9 m/s^2
    sideways), at path time s(tau) spun up from rest: s' = tau / RAMP_S until RAMP_S."""
    w = 0.75
    s, ds, dds = (tau * tau / (2 * RAMP_S), tau / RAMP_S, 1 / RAMP_S) if tau < RAMP_S else (
        tau - RAMP_S / 2, 1.0, 0.0)  # fmt: skip
    pos = (6.0 * math.sin(w * s), 4.0 * math.sin(2 * w * s), -5.0)
    d1 = (6.0 * w * math.cos(w * s), 8.0 * w * math.cos(2 * w * s), 0.0)  # d pos / ds
    d2 = (-6.0 * w * w * math.sin(w * s), -16.0 * w * w * math.sin(2 * w * s), 0.0)
    vel = (d1[0] * ds, d1[1] * ds, 0.0)
    acc = (d2[0] * ds * ds + d1[0] * dds, d2[1] * ds * ds + d1[1] * dds, 0.0)
    return pos, vel, acc


def test_figure_eight_makes_the_law_switch(rig: Rig) -> None:
    g = rig.ground
    start, _, _ = _figure_eight(0.0)
    rig.offboard.set_position_ned(PositionNedYaw(*start, yaw_deg=0.0))
    g.hold_near(start, 0.4, 20.0, 0.5, "figure eight start")
    g.texts.clear()
    wall0 = time.monotonic()
    switched: list[Any] = []

    def stream_and_look(then: Callable[[], bool]) -> Callable[[], bool]:
        def check() -> bool:
            tau = (time.monotonic() - wall0) * SPEED  # the autopilot's time, near enough
            pos, vel, acc = _figure_eight(tau)
            rig.offboard.set_position_velocity_acceleration_ned(
                PositionNedYaw(*pos, yaw_deg=0.0), VelocityNedYaw(*vel, yaw_deg=0.0),
                AccelerationNed(*acc),
            )  # fmt: skip
            events = [e for e in map(parse_event, g.texts) if e is not None]
            switched.extend(e for e in events if e.kind == "switch")
            g.texts.clear()
            return then()

        return check

    g.wait(stream_and_look(lambda: bool(switched)), 25.0, "a switch event on the figure eight")
    assert switched[0].law.value == "geometric" and switched[0].p > 0.65  # P_th
    # and the vehicle flies the figure (it is not held at its start)
    g.wait(stream_and_look(lambda: math.dist(g.position(), start) > 3.0), 10.0, "on the figure")
    rig.offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -5.0, 0.0))
    g.hold_near((0.0, 0.0, -5.0), 0.5, 20.0, 0.5, "back to the middle")


def test_offboard_loss_failsafe(rig: Rig) -> None:
    g = rig.ground
    rig.offboard.stop()  # MAVSDK stops its stream and asks for HOLD
    g.wait(lambda: g.mode() == MODES["LOITER"], 2.0 * SPEED, "hold after stop")
    g.set_param("COM_OF_LOSS_T", 1.0)  # PX4's default; this stream is paced in autopilot time
    # a pymavlink stream at 10 Hz (autopilot time), OFFBOARD, then the stream stops
    g.texts.clear()
    last = -1.0

    def streaming(then: Callable[[], bool]) -> Callable[[], bool]:
        """``then``, sending a setpoint every 0.1 s of autopilot time meanwhile."""

        def check() -> bool:
            nonlocal last
            if g.t - last >= 0.1:
                last = g.t
                g.conn.mav.set_position_target_local_ned_send(
                    0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0b110111111000, 1.0, 0, -5.0,
                    0, 0, 0, 0, 0, 0, 0, 0)  # fmt: skip
            return then()

        return check

    t_first = g.t
    g.wait(streaming(lambda: g.t - t_first > 0.5), 5.0, "streaming")
    g.conn.mav.command_long_send(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, *MODES["OFFBOARD"], 0, 0, 0, 0)
    g.wait(streaming(lambda: "mode offboard" in g.texts), 5.0, "OFFBOARD")
    t_stop = last  # no more setpoints after this one
    g.wait(lambda: any("offboard lost" in t for t in g.texts), 5.0, "offboard-loss failsafe")
    lost = next(t for t in g.texts if "offboard lost" in t)
    silence = float(lost.split("(")[1].split(" s")[0])
    assert 1.0 <= silence < 1.2, lost  # COM_OF_LOSS_T = 1 s (PX4's), in autopilot time
    assert "hold" in lost  # COM_OBL_RC_ACT = 0 (PX4's): position mode, no sticks: hold
    g.wait(lambda: g.mode() == MODES["LOITER"], 2.0 * SPEED, "hold after the loss")  # 1 Hz wall
    assert g.t - t_stop >= 1.0


def test_goto_location_mavsdk(rig: Rig) -> None:
    g = rig.ground
    target = (-3.0, 5.0, -6.0)
    lat, lon, alt = ned_to_geodetic(np.array(target), HOME)
    rig.action.goto_location(lat, lon, alt, 0.0)
    g.hold_near(target, 0.3, 20.0, 2.0, "goto_location")
    assert g.mode() == MODES["LOITER"]  # Go to holds there (PX4's Hold)


def test_reposition_command_int(rig: Rig) -> None:
    g = rig.ground
    target = (-1.0, 2.0, -4.0)
    lat, lon, _ = ned_to_geodetic(np.array(target), HOME)
    xy = (round(lat * 1e7), round(lon * 1e7))
    # a frame it cannot take: DENIED, the vehicle stays
    result = g.command(M.MAV_CMD_DO_REPOSITION, -1, 1, 0, math.nan,
                       frame=M.MAV_FRAME_LOCAL_NED, xyz=(*xy, 3.0))  # fmt: skip
    assert result == M.MAV_RESULT_DENIED and g.mode() == MODES["LOITER"]
    assert any("frame 1 unsupported" in t for t in g.texts)
    # altitude above home, 1.5 m/s, keep the heading
    yaw0 = g.last["ATTITUDE"].yaw
    t0, start = g.t, g.position()
    result = g.command(M.MAV_CMD_DO_REPOSITION, 1.5, 1, 0, math.nan,
                       frame=M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, xyz=(*xy, 4.0))  # fmt: skip
    assert result == M.MAV_RESULT_ACCEPTED
    g.hold_near(target, 0.3, 30.0, 1.0, "DO_REPOSITION COMMAND_INT")
    took = g.t - t0
    assert took > math.dist(start, target) / 1.5  # no faster than the speed asked
    assert abs(g.last["ATTITUDE"].yaw - yaw0) < 0.1
    assert g.mode() == MODES["LOITER"]
