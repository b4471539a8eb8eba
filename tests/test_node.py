"""The autopilot node without sockets: scripted exchanges, as h11's tests drive a Connection.

Every message goes through the MAVLink codec (packed by its sender, decoded by
the receiver) but never through a socket; the wall clock is a number the test
chooses. The flying cases use the simulated vehicle in process (the messages
``sim serve`` sends), so a whole flight takes a few seconds and no sleeps.
"""

from __future__ import annotations

import math
import os
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402

from autopilot.core import warm_up  # noqa: E402
from autopilot.flight.modes import Mode  # noqa: E402
from autopilot.link import gcs as gcs_link  # noqa: E402
from autopilot.link.gcs import GCS  # noqa: E402
from autopilot.node import (  # noqa: E402
    SENS_LOSS_WALL_FLOOR_S,
    SIM,
    AutopilotNode,
    AutopilotOptions,
    sensor_loss_wall_s,
)
from autopilot.supervisor import Variant  # noqa: E402
from mavcontract.hil import (  # noqa: E402
    BATTERY_PERIOD_US,
    battery_message,
    rotor_thrusts_from_controls,
)
from mavcontract.presets import NOISE_PRESETS, Home, get_preset  # noqa: E402
from sim.hil import sensor_messages  # noqa: E402
from sim.vehicle import hover_state  # noqa: E402
from sim.world import SimulatedVehicle  # noqa: E402

PAPER = get_preset("paper")
TS_US = int(round(PAPER.sim.ts_s * 1e6))
STATION = (0, ("127.0.0.1", 14550))  # the peer token a runner would give: (link, address)
ARM, TAKEOFF = M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF


class Bench:
    """One node and the simulated vehicle in process, on a wall clock the test advances.

    Each :meth:`step` is one lockstep exchange: the vehicle's messages in, the
    actuator reply out and applied, then the node's tick (as ``autopilot serve``
    runs it after sending the reply). Ground-station output is kept in ``out``.
    """

    def __init__(self, trajectory: str | None = None, speed: float = math.inf) -> None:
        warm_up(PAPER)
        opts = AutopilotOptions(PAPER, Variant.DUAL, trajectory, gcs=["udpout:127.0.0.1:1"],
                                speed=speed)  # fmt: skip
        self.lines: list[str] = []
        self.node = AutopilotNode(opts, echo=self.lines.append)
        self.world = SimulatedVehicle(PAPER.vehicle, hover_state(), NOISE_PRESETS["mems"],
                                      np.random.default_rng([0, 1]), 0.0, None)  # fmt: skip
        self.sim_mav = M.MAVLink(None, srcSystem=1, srcComponent=51)
        self.ap_mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self.client = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.rx = M.MAVLink(None)
        self.j = 0
        self.wall = 100.0
        self.out: list[tuple[Any, Any]] = []
        self.replies: list[bytes] = []

    def wire(self, msg: Any, mav: Any) -> Any:
        return self.rx.decode(bytearray(msg.pack(mav)))

    def sensor_msgs(self) -> list[Any]:
        t = self.j * PAPER.sim.ts_s
        truth = self.world.truth(t).copy()
        msgs = sensor_messages(self.world.sense(t), truth, self.j * TS_US, Home())
        if self.j * TS_US % BATTERY_PERIOD_US == 0:  # a full pack, as sim serve reports it
            msgs.append(battery_message(1.0, 16.8, 10.0, PAPER.battery.cells, 0.0))
        return [self.wire(m, self.sim_mav) for m in msgs]

    def step(self, n: int = 1, wall_dt: float = 0.001) -> None:
        for _ in range(n):
            reply = None
            for m in self.sensor_msgs():
                for dest, msg in self.node.on_sim(m, self.wall):
                    assert dest == SIM
                    reply = self.wire(msg, self.ap_mav)
            assert reply is not None and reply.time_usec == self.j * TS_US
            self.replies.append(bytes(reply.get_msgbuf()))
            t = self.j * PAPER.sim.ts_s
            rotors = rotor_thrusts_from_controls(reply.controls, PAPER.vehicle.rotor_max_thrust_n)
            self.world.actuate(t, bool(reply.mode & 128), rotors, PAPER.sim.ts_s,
                               PAPER.sim.substeps)  # fmt: skip
            self.tick()
            self.j += 1
            self.wall += wall_dt

    def tick(self) -> None:
        self.out += [o for o in self.node.tick(self.wall) if o[0] != SIM]

    def send(self, msg: Any) -> list[tuple[Any, Any]]:
        """A ground-station message in; the node's answer (also kept in ``out``)."""
        got = self.node.on_gcs(self.wire(msg, self.client), STATION, self.wall)
        self.out += got
        return got

    def command(self, cmd: int, *p: float) -> int:
        params = list(p) + [0.0] * (7 - len(p))
        got = self.send(M.MAVLink_command_long_message(1, 1, cmd, 0, *params))
        acks = [m for _, m in got if m.get_type() == "COMMAND_ACK" and m.command == cmd]
        assert len(acks) == 1, got
        return int(acks[0].result)

    def texts(self) -> list[str]:
        return [m.text for _, m in self.out if m.get_type() == "STATUSTEXT"]

    def until(self, cond: Any, max_steps: int, what: str) -> None:
        for _ in range(max_steps):
            if cond():
                return
            self.step()
        raise AssertionError(f"no {what} in {max_steps} steps; said {self.texts()[-6:]}")


@pytest.fixture(scope="module")
def aligned() -> Bench:
    bench = Bench()
    bench.until(lambda: bench.node.ap.estimator.aligned, 2000, "alignment")
    return bench


def test_lockstep_reply_resend_and_stale() -> None:
    # Given a node and one step of sensor data
    b = Bench()
    msgs = b.sensor_msgs()
    replies = [o for m in msgs for o in b.node.on_sim(m, b.wall)]
    # Then exactly one HIL_ACTUATOR_CONTROLS, to the vehicle, with the step's time
    assert [(d, m.get_type(), m.time_usec) for d, m in replies] == [
        (SIM, "HIL_ACTUATOR_CONTROLS", 0)
    ]
    # When the vehicle sends the step again (its reply was lost): the same answer, no new step
    sensor = next(m for m in msgs if m.get_type() == "HIL_SENSOR")
    again = b.node.on_sim(sensor, b.wall)
    assert [m for d, m in again if d == SIM] == [replies[0][1]] and b.node.last_us == 0
    b.step()  # then the next steps
    b.step()
    # A step older than the last one answered is ignored
    assert b.node.on_sim(sensor, b.wall) == []


def test_the_step_reply_comes_before_its_follow_up_work() -> None:
    # The reply is all on_sim returns (the runner sends it at once); telemetry comes from tick
    b = Bench()
    out = [o for m in b.sensor_msgs() for o in b.node.on_sim(m, b.wall)]
    assert [d for d, _ in out] == [SIM]
    assert b.node.next_wake() == -math.inf  # the follow-up is due now
    follow = b.node.tick(b.wall)
    kinds = {m.get_type() for d, m in follow if d is GCS}
    assert {"HEARTBEAT", "SYS_STATUS", "HOME_POSITION", "NAMED_VALUE_FLOAT"} <= kinds
    assert b.node.next_wake() > b.wall


def test_telemetry_is_built_only_when_due() -> None:
    b = Bench()
    calls = []
    real = b.node._build_snapshot

    def counting(*args: Any) -> Any:
        calls.append(1)
        return real(*args)

    b.node._build_snapshot = counting  # type: ignore[method-assign]
    b.step(100)  # one second of sim time at 100 Hz
    named = [m for d, m in b.out if d is GCS and m.get_type() == "NAMED_VALUE_FLOAT"]
    assert len(named) == 10 * 5  # 10 Hz, five values each
    # at most one snapshot per default stream period (ATTITUDE 15 Hz the fastest; their
    # rates add up to 51.5 Hz) plus the heartbeat's: far fewer than the 100 steps
    assert 15 <= len(calls) <= 53, len(calls)


def test_sensor_loss_counts_wall_time_with_a_floor() -> None:
    # --speed max: FS_SENS_LOSS_T (1 s) counts as wall seconds, never under the floor
    assert sensor_loss_wall_s(1.0, math.inf) == SENS_LOSS_WALL_FLOOR_S
    assert sensor_loss_wall_s(30.0, math.inf) == 30.0
    assert sensor_loss_wall_s(30.0, 4.0) == 7.5
    assert sensor_loss_wall_s(1.0, 4.0) == SENS_LOSS_WALL_FLOOR_S
    b = Bench()
    # A vehicle merely slow (a step every 0.5 s of wall time, 20x slower than real time)
    for _ in range(5):
        b.wall += 0.5
        b.tick()
        b.step(wall_dt=0.0)
    assert not any("sensor loss" in line for line in b.lines)
    # A silent one is lost once the floor has passed, not before; the runner is woken then
    last = b.wall
    while b.node.next_wake() < last + SENS_LOSS_WALL_FLOOR_S:
        b.wall = b.node.next_wake()
        b.tick()
    assert b.node.next_wake() == pytest.approx(last + SENS_LOSS_WALL_FLOOR_S)
    b.wall = last + SENS_LOSS_WALL_FLOOR_S - 1e-3
    b.tick()
    assert not b.node.sensors_lost
    b.wall = last + SENS_LOSS_WALL_FLOOR_S + 1e-3
    b.tick()
    b.tick()
    assert b.node.sensors_lost
    assert sum("sensor loss" in line for line in b.lines) == 1
    b.step()
    assert not b.node.sensors_lost and any("sensors back" in line for line in b.lines)
    # The autopilot itself stalled 5 s (no tick at all): a datagram may be waiting, so the
    # first tick after the gap does not call it a loss; the runner reads, then ticks again
    b.wall += 5.0
    b.tick()
    assert not b.node.sensors_lost
    b.step()  # the waiting step
    assert sum("sensor loss" in line for line in b.lines) == 1


def _fly_to_hold(b: Bench) -> None:
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(TAKEOFF) == M.MAV_RESULT_ACCEPTED
    b.until(lambda: b.node.ap.mode is Mode.HOLD, 3000, "hold")


def test_refused_mode_changes_are_not_acked_as_accepted() -> None:
    b = Bench()
    b.until(lambda: b.node.ap.estimator.aligned and b.node.guard.prearm(
        b.node.ap, True, b.node.hil.last_fix, b.node.gcs.missions, b.node.hil.charge) is None,
        3000, "pre-arm checks")  # fmt: skip
    # Not armed: a landing is not possible now (a takeoff is: it flies on the arm)
    assert b.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_DENIED
    assert any("land refused: not armed" in t for t in b.texts())
    # A 3 m fence under the 2.5 m + climb: the geofence failsafe holds the vehicle
    b.send(M.MAVLink_param_set_message(1, 1, b"GF_MAX_VER_DIST", 2.0, M.MAV_PARAM_TYPE_REAL32))
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(TAKEOFF) == M.MAV_RESULT_ACCEPTED
    b.until(lambda: any("Failsafe: geofence" in t for t in b.texts()), 3000, "geofence")
    assert b.node.ap.mode is Mode.HOLD
    # During the failsafe, a less safe mode is refused: TEMPORARILY_REJECTED, with the reason
    before = len(b.out)
    set_mission = (M.MAV_CMD_DO_SET_MODE, 1, 4, 4)  # PX4 AUTO.MISSION
    assert b.command(*set_mission) == M.MAV_RESULT_TEMPORARILY_REJECTED
    said = [m.text for _, m in b.out[before:] if m.get_type() == "STATUSTEXT"]
    assert said == ["mission refused: failsafe active (geofence)"]
    assert b.node.ap.mode is Mode.HOLD
    # A safer one is taken at once
    assert b.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    assert b.node.ap.mode is Mode.LAND
    b.until(lambda: not b.node.ap.armed, 3000, "landing")
    # Disarmed on the ground, a landing is refused, not accepted
    assert b.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_DENIED


def _count(out: list[tuple[Any, Any]], kind: str) -> int:
    return sum(m.get_type() == kind for _, m in out)


def test_a_flood_of_list_requests_is_paced_and_leaves_the_flight_alone() -> None:
    # Two identical flights of 2 s; during the second, the ground station sends
    # 2000 PARAM_REQUEST_LIST and 2000 MISSION_REQUEST_LIST in 1 s of wall time.
    quiet, flooded = Bench(), Bench()
    for b in (quiet, flooded):
        b.until(lambda b=b: b.node.ap.estimator.aligned, 2000, "alignment")
        b.step(20)
        b.out.clear()
        assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
        assert b.command(TAKEOFF) == M.MAV_RESULT_ACCEPTED
        b.replies.clear()
    count = flooded.node.store.count
    requests = 0
    for _ in range(200):  # 200 steps, 5 ms of wall time apart: 1 s
        for _ in range(10):
            flooded.send(M.MAVLink_param_request_list_message(1, 1))
            flooded.send(M.MAVLink_mission_request_list_message(1, 1, 0))
            requests += 2
        flooded.step(wall_dt=0.005)
        quiet.step(wall_dt=0.005)
    flood_s = 1.0
    for b in (quiet, flooded):
        b.step(200, wall_dt=0.005)  # one more second: the stream finishes
    assert requests == 4000
    # the flight is the same step for step, bit for bit
    assert flooded.replies == quiet.replies and len(quiet.replies) == 400
    values = [m for _, m in flooded.out if m.get_type() == "PARAM_VALUE"]
    rate = gcs_link.PARAM_BURST / gcs_link.PARAM_BURST_S
    # paced: never more than the rate allows over the 2 s, however many requests came
    assert len(values) <= rate * 2.0 + gcs_link.PARAM_BURST
    # and complete: after the last request every parameter was sent once more
    assert {m.param_index for m in values} == set(range(count))
    assert not flooded.node.gcs._param_streams  # done, not still streaming
    # MISSION_COUNT: at most one per MISSION_LIST_MIN_S (the last request answered too)
    counts = _count(flooded.out, "MISSION_COUNT")
    assert 1 <= counts <= flood_s / gcs_link.MISSION_LIST_MIN_S + 2
    assert _count(quiet.out, "PARAM_VALUE") == 0
    print(
        f"flood: {requests} list requests in {flood_s:g} s -> {len(values)} PARAM_VALUE "
        f"({count} parameters) and {counts} MISSION_COUNT over 2 s; flight bit-identical"
    )


def test_param_list_to_two_peers_shares_the_rate(aligned: Bench) -> None:
    b = aligned
    b.out.clear()
    other = (1, ("127.0.0.1", 14540))
    b.send(M.MAVLink_param_request_list_message(1, 1))
    b.out += b.node.on_gcs(b.wire(M.MAVLink_param_request_list_message(1, 1), b.client),
                           other, b.wall)  # fmt: skip
    count = b.node.store.count
    for _ in range(2 * count):
        b.wall += gcs_link.PARAM_BURST_S
        b.tick()
    for peer in (STATION, other):
        got = [m.param_index for d, m in b.out if d == peer and m.get_type() == "PARAM_VALUE"]
        assert sorted(got) == list(range(count)), peer  # each peer: every value, once


def test_the_autopilot_log_has_one_clock() -> None:
    """Every ``t=... s`` line the node prints in a step carries that step's sim time (the
    supervisor's flight time only in brackets), so mode lines and events read in order."""
    import re

    b = Bench("T1F")
    stamp = re.compile(r"^t=([0-9.]+) s ")
    stamped: list[tuple[float, float, str]] = []  # (step sim time, printed t, line)
    while not any(" switch " in line for _, _, line in stamped) and b.j < 1500:
        before = len(b.lines)
        t_step = b.j * PAPER.sim.ts_s
        b.step()
        for line in b.lines[before:]:
            if (m := stamp.match(line)) is not None:
                stamped.append((t_step, float(m.group(1)), line))
    events = [s for s in stamped if " switch " in s[2] or " warning " in s[2]]
    assert events, b.lines[-10:]
    for t_step, printed, line in stamped:
        assert abs(printed - t_step) <= PAPER.sim.ts_s, line
    for _, printed, line in events:  # the flight began after the 2 s alignment run-in
        flight = float(re.search(r"flight t=([0-9.]+) s", line).group(1))  # type: ignore[union-attr]
        assert printed - flight >= PAPER.estimator.align_s - 0.05, line


def test_a_takeoff_asked_before_arming_is_flown_on_the_arm() -> None:
    # PX4's behaviour (Commander: NAV_TAKEOFF changes the mode, armed or not)
    b = Bench()
    assert b.command(TAKEOFF) == M.MAV_RESULT_DENIED  # no estimate yet: it could not fly it
    assert any("takeoff refused: no state estimate yet" in t for t in b.texts())
    b.until(lambda: b.node.snapshot() is not None and b.node.snapshot().prearm_ok, 3000,
            "pre-arm checks")  # fmt: skip
    assert b.command(TAKEOFF) == M.MAV_RESULT_ACCEPTED
    takeoff = gcs_link.encode_custom_mode(gcs_link.PX4_MODES[Mode.TAKEOFF])
    assert b.node.gcs.custom_mode(b.node.snapshot()) == takeoff  # the HEARTBEAT says TAKEOFF
    b.step(100)
    assert not b.node.ap.armed and -b.world.truth(0.0)[2] < 0.01  # it waits for the arm
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    assert "mode takeoff" in b.texts()
    b.until(lambda: b.node.ap.mode is Mode.HOLD, 3000, "hold")
    assert -b.world.truth(0.0)[2] == pytest.approx(PAPER.mission.takeoff_alt_m, abs=0.3)


def test_a_land_speed_set_by_parameter_is_the_speed_the_vehicle_lands_at() -> None:
    """PARAM_SET MPC_LAND_SPEED reaches LAND's descent: true vertical speed near the
    ground, after a takeoff to MIS_TAKEOFF_ALT (2.5 m, under MPC_LAND_ALT2)."""
    b = Bench()
    b.until(lambda: b.node.snapshot() is not None and b.node.snapshot().prearm_ok, 3000,
            "pre-arm checks")  # fmt: skip
    b.send(M.MAVLink_param_set_message(1, 1, b"MPC_LAND_SPEED", 0.4, M.MAV_PARAM_TYPE_REAL32))
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    assert b.command(TAKEOFF) == M.MAV_RESULT_ACCEPTED
    b.until(lambda: b.node.ap.mode is Mode.HOLD, 3000, "hold")
    assert b.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
    speeds = []
    for _ in range(3000):
        b.step()
        x = b.world.truth(0.0)
        if 0.5 < -x[2] < 1.5:
            speeds.append(float(x[5]))  # NED velocity down [m/s]
        if not b.node.ap.armed:
            break
    assert not b.node.ap.armed  # landed and disarmed
    assert np.median(speeds) == pytest.approx(0.4, abs=0.05)
