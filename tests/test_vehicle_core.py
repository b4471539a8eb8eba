"""The vehicle's lockstep core (sim.hil.VehicleCore) on a fake clock: no sockets, no sleeps.

Every message goes through the real MAVLink codec (packed and parsed back),
as the runner would send it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract.hil import ARMED_FLAG, LOCKSTEP_FLAG
from mavcontract.udp import mavlink
from sim.hil import MIN_RESEND_WALL_S, STALL_SAY_S, ServeOptions, VehicleCore

AP = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
RX = mavlink.MAVLink(None)
STEP_US = 10_000


def _wire(msg: Any) -> Any:
    return RX.decode(bytearray(msg.pack(AP)))


def _reply(t_us: int, thrust: float = 0.5, armed: bool = False) -> Any:
    controls = [thrust] * 4 + [0.0] * 12
    mode = 1 | (ARMED_FLAG if armed else 0)
    return _wire(AP.hil_actuator_controls_encode(t_us, controls, mode, LOCKSTEP_FLAG))


def _heartbeat() -> Any:
    return _wire(AP.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4,
                                     0, 0, 0))  # fmt: skip


def _core(**kw: Any) -> VehicleCore:
    opts = ServeOptions(speed=math.inf, **kw)
    return VehicleCore(opts)


def _sensor_time(msgs: list[Any]) -> int:
    (sensor,) = [_wire(m) for m in msgs if m.get_type() == "HIL_SENSOR"]
    return int(sensor.time_usec)


def test_the_autopilot_talks_first_then_each_step_waits_for_its_reply() -> None:
    core = _core()
    assert core.tick(0.0) == [] and core.wake_at == math.inf  # nobody to talk to yet
    first = core.receive(_heartbeat(), 1.0)
    assert _sensor_time(first) == 0
    assert core.receive(_reply(STEP_US), 1.001) == []  # not the step asked for
    assert core.receive(_heartbeat(), 1.002) == [] and core.step == 0
    nxt = core.receive(_reply(0), 1.003)
    assert _sensor_time(nxt) == STEP_US and core.step == 1
    assert core.receive(_reply(0), 1.004) == [] and core.step == 1  # a duplicate: ignored


def test_a_lost_step_is_sent_again_until_answered() -> None:
    core = _core()
    first = core.receive(_heartbeat(), 0.0)
    assert core.tick(MIN_RESEND_WALL_S / 2) == []
    assert core.wake_at == MIN_RESEND_WALL_S
    again = core.tick(MIN_RESEND_WALL_S)
    assert [m.pack(AP) for m in again] == [m.pack(AP) for m in first]
    assert _sensor_time(core.receive(_reply(0), 0.03)) == STEP_US


def test_a_slow_autopilot_is_waited_for_and_a_gone_one_given_up() -> None:
    core = _core(give_up_s=10.0)
    core.receive(_heartbeat(), 0.0)
    t = 0.0
    while t < 60.0:  # a minute without the reply, but heartbeats: alive, waited for
        t += 0.5
        core.tick(t)
        if t % 1.0 == 0:
            core.receive(_heartbeat(), t)
    assert core.exit_code is None and core.step == 0
    assert sum("lockstep waits for the autopilot" in line for line in core.lines) == 1
    assert f"no actuator reply for {STALL_SAY_S:g} s" in core.lines[0]
    core.receive(_reply(0), t)
    assert core.step == 1 and "lockstep resumed" in core.lines[-1]
    # then silence: no datagram at all for more than --give-up
    core.tick(t + 9.9)
    assert core.exit_code is None
    core.tick(t + 10.1)
    assert core.exit_code == 3 and "giving up" in core.lines[-1]


def test_pacing_at_speed_2_sends_each_step_when_due() -> None:
    core = VehicleCore(ServeOptions(speed=2.0))
    core.receive(_heartbeat(), 100.0)
    assert core.receive(_reply(0), 100.001) == []  # step 1 is due at 100 + 0.01 / 2
    assert core.wake_at == pytest.approx(100.005)
    assert _sensor_time(core.tick(100.005)) == STEP_US


def test_done_after_the_duration() -> None:
    core = _core(duration_s=0.05)
    msgs = core.receive(_heartbeat(), 0.0)
    while core.exit_code is None:
        msgs = core.receive(_reply(_sensor_time(msgs)), 0.0)
    assert core.exit_code == 0 and core.step == 5 and len(core.log.rows) == 5
    assert core.lines[-1].startswith("done at t=0.05 s")


def test_without_lockstep_it_steps_on_the_clock_with_the_last_command() -> None:
    core = VehicleCore(ServeOptions(speed=1.0, lockstep=False))
    core.receive(_heartbeat(), 0.0)
    assert core.step == 1  # the first step flown at once, with no command
    core.receive(_reply(0, thrust=0.25, armed=True), 0.001)
    assert core.armed and np.allclose(core.rotors, core.rotors[0])
    core.tick(0.009)
    assert core.step == 1
    core.tick(0.010)
    assert core.step == 2


# Any interleaving of replies (right, stale, future, repeated), heartbeats and clock
# ticks: the vehicle steps exactly once per answered step, in order, never without
# its reply, and gives up only after give_up_s of silence.
EVENTS = st.lists(
    st.tuples(st.sampled_from(["reply", "stale", "future", "heartbeat", "tick"]),
              st.floats(0.0, 4.0)),
    max_size=60,
)  # fmt: skip


@settings(max_examples=60, deadline=None)
@given(EVENTS)
def test_any_interleaving_steps_once_per_answer(events: list[tuple[str, float]]) -> None:
    core = _core(give_up_s=3.0)
    now = 0.0
    pending = _sensor_time(core.receive(_heartbeat(), now))
    heard = now
    answered = 0
    for kind, dt in events:
        now += dt
        if core.exit_code is not None:
            break
        if kind == "stale" and pending == 0:
            continue  # no step before the first
        if kind == "tick":
            silent = now - heard > 3.0
            core.tick(now)
            assert (core.exit_code == 3) == silent
            continue
        offset = {"reply": 0, "stale": -STEP_US, "future": STEP_US}.get(kind)
        msg = _heartbeat() if offset is None else _reply(pending + offset)
        out = core.receive(msg, now)
        heard = now
        if kind == "reply":
            answered += 1
            pending = _sensor_time(out)
    assert core.step == answered == len(core.log.rows)
    assert [row[0] for row in core.log.rows] == [k * 0.01 for k in range(answered)]
