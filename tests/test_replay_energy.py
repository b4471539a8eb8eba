"""``gcs replay`` energy: since the log's first arming, or "not in log" (issue 14): an idle
log must not report energy left over from a flight it never saw."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from gcs.flightlog import FlightRecord

MAV = mavlink2.MAVLink(None)
ARMED = 128  # MAV_MODE_FLAG_SAFETY_ARMED


def _heartbeat(armed: bool) -> object:
    return MAV.heartbeat_encode(2, 12, ARMED if armed else 0, 0, 4)  # quadrotor, PX4


def _energy(joules: float, t_ms: int = 0) -> object:
    return MAV.named_value_float_encode(t_ms, b"E_J", joules)


def test_an_idle_log_has_no_energy() -> None:
    """A vehicle that stays disarmed, holding 14.9 kJ from an earlier flight."""
    record = FlightRecord()
    for _ in range(5):
        record.add(_heartbeat(False))
        record.add(_energy(14_900.0))
    assert record.energy_kj() is None and record.summary()["energy_kj"] is None


def test_a_log_that_begins_armed_counts_only_later_armings() -> None:
    record = FlightRecord()
    for msg in (_heartbeat(True), _energy(5000.0), _heartbeat(False), _energy(5200.0)):
        record.add(msg)
    assert record.energy_kj() is None  # that flight's arming is not in the log
    for msg in (_heartbeat(True), _energy(100.0), _energy(900.0), _heartbeat(False)):
        record.add(msg)
    assert record.energy_kj() == pytest.approx(0.9)


def test_a_ground_station_heartbeat_is_not_the_vehicle_arming() -> None:
    record = FlightRecord()
    record.add(_heartbeat(False))
    record.add(MAV.heartbeat_encode(6, 8, ARMED, 0, 4))  # a GCS, MAV_AUTOPILOT_INVALID
    record.add(_energy(700.0))
    assert record.energy_kj() is None


# a log as a sequence of ("hb", armed) and ("e", joules) messages
STEP = st.one_of(st.tuples(st.just("hb"), st.booleans()),
                 st.tuples(st.just("e"), st.floats(0.0, 1e6)))  # fmt: skip


@settings(max_examples=200, deadline=None)
@given(st.lists(STEP, max_size=40))
def test_energy_is_the_sum_of_each_armings_last_value(log: list[tuple[str, object]]) -> None:
    """E_J resets at each arming: the energy since the log's first arming is the sum over
    the armings seen (disarmed -> armed) of the last E_J after each."""
    record = FlightRecord()
    armed: bool | None = None
    per_arming: list[float | None] = []
    for kind, value in log:
        if kind == "hb":
            if value and armed is False:
                per_arming.append(None)
            armed = bool(value)
            record.add(_heartbeat(bool(value)))
        else:
            if per_arming:
                per_arming[-1] = float(MAV.named_value_float_encode(0, b"E_J", value).value)
            record.add(_energy(float(value)))
    seen = [e for e in per_arming if e is not None]
    expected = sum(seen) / 1e3 if seen else None
    got = record.energy_kj()
    assert (got is None) == (expected is None)
    if expected is not None:
        assert got == pytest.approx(expected, rel=1e-6)
