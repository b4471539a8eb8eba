"""The telemetry schedule (autopilot/link/schedule.py) against the rule it implements,
written out plainly: every step, each stream in table order is sent if its time has
come, and moves on by one interval (or to t + interval when it was far behind)."""

from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from autopilot.link.schedule import SLACK_S, StreamSchedule

TABLE = {30: 1 / 15, 31: 0.1, 33: 0.2, 1: 1.0, 250: -1.0, 245: 1.0, 147: 2.0}


class PlainRule:
    """The rule as the link applied it before: visit every stream at every step."""

    def __init__(self, table: dict[int, float]) -> None:
        self.intervals = dict(table)
        self.next: dict[int, float] = {}

    def take_due(self, t: float) -> list[int]:
        ids = []
        for msg_id, interval in self.intervals.items():
            if interval <= 0:
                continue
            due = self.next.get(msg_id, 0.0)
            if t + SLACK_S < due:
                continue
            self.next[msg_id] = max(due + interval, t) if due > -math.inf else t + interval
            ids.append(msg_id)
        return ids

    def set_interval(self, msg_id: int, interval_s: float) -> None:
        self.intervals[msg_id] = interval_s
        self.next.pop(msg_id, None)

    def send_now(self, msg_id: int) -> None:
        if self.intervals.get(msg_id, 0.0) > 0:
            self.next[msg_id] = -math.inf


intervals = st.one_of(st.just(-1.0), st.sampled_from([0.004, 0.01, 0.05, 1 / 15, 0.25, 1.0]),
                      st.floats(1e-4, 5.0))  # fmt: skip
actions = st.lists(
    st.one_of(
        st.tuples(st.just("step"), st.floats(0.0, 0.3)),
        st.tuples(st.just("set"), st.sampled_from(sorted(TABLE)), intervals),
        st.tuples(st.just("now"), st.sampled_from(sorted(TABLE))),
    ),
    max_size=300,
)


@settings(max_examples=300, deadline=None)
@given(actions)
def test_the_heap_sends_what_the_plain_rule_sends_in_the_same_order(steps: list[tuple]) -> None:
    fast, plain = StreamSchedule(TABLE), PlainRule(TABLE)
    t = 0.0
    for action in steps:
        if action[0] == "step":
            t += action[1]
            assert fast.take_due(t) == plain.take_due(t), t
            due = [plain.next.get(i, 0.0) for i, v in plain.intervals.items() if v > 0]
            assert fast.next_due == min(due, default=math.inf)
        elif action[0] == "set":
            fast.set_interval(action[1], action[2])
            plain.set_interval(action[1], action[2])
        else:
            fast.send_now(action[1])
            plain.send_now(action[1])


def test_a_stream_at_every_step_and_one_at_1_hz() -> None:
    sched = StreamSchedule({1: 1.0, 250: 0.01})
    sent = {1: 0, 250: 0}
    for k in range(1000):  # 10 s at 100 Hz
        for msg_id in sched.take_due(k * 0.01):
            sent[msg_id] += 1
    assert sent == {1: 10, 250: 1000}


def test_off_streams_are_never_due() -> None:
    sched = StreamSchedule({1: -1.0, 2: 0.0})
    assert sched.next_due == math.inf
    assert sched.take_due(100.0) == []
    sched.send_now(1)
    assert sched.take_due(100.0) == []
