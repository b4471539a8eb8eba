"""DO_JUMP, NAV_DELAY, DO_SET_ACTUATOR, COMPONENT_ARM_DISARM and an AMSL frame, flown.

One SITL (``--speed 8``, lockstep), one pymavlink ground station, one flight
of a small mission that has them all (every wait bounded in autopilot time):

====  ======================  =============================================
seq   item                    what the test checks
====  ======================  =============================================
0     NAV_TAKEOFF 3 m (rel)
1     NAV_WAYPOINT 4 m up,    frame 0 (MAV_FRAME_GLOBAL, AMSL = home + 4 m):
      frame 0                 reached at 4 m above home, not 4 m AMSL
2     NAV_WAYPOINT 4 m east   (1 and 2: hold 0.5 s, acceptance radius 2 m)
3     DO_SET_ACTUATOR         ACTUATOR_OUTPUT_STATUS outputs 5-6 = 0.5, -0.25
4     DO_JUMP to 1, repeat 2  items 1-3 reached 3 times; MISSION_CURRENT
                              goes back to 1 after each 3, twice
5     NAV_DELAY 3 s           reached 3-4.5 s after the last visit of 3
6     NAV_LAND                reached at touchdown
7     NAV_DELAY 2 s           on the ground, armed, motors idle
8     COMPONENT_ARM_DISARM 0  disarms, 2 s or more after the touchdown
                              (the auto-disarm on landing would be at once)
====  ======================  =============================================

Then, on the ground: MISSION_CURRENT is COMPLETE at item 8; DO_SET_ACTUATOR
as a COMMAND_LONG sets output 7 (and a set index other than 0 is DENIED);
MISSION_SET_CURRENT onto the DO_JUMP makes its target current, as PX4 does.
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import pytest
from sitl_ground import Ground, M

from gcs.link import upload_mission
from gcs.missionfile import FileItem
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import Home

LAT0, LON0, ALT0 = Home().lat_deg, Home().lon_deg, Home().alt_m
NAN = math.nan
EAST = 4.0 / (111_320.0 * math.cos(math.radians(LAT0)))  # 4 m in longitude degrees
MISSION = [
    FileItem(6, 22, (0, 0, 0, NAN), LAT0, LON0, 3.0),
    FileItem(0, 16, (0.5, 2.0, 0, NAN), LAT0, LON0, ALT0 + 4.0),  # AMSL
    FileItem(6, 16, (0.5, 2.0, 0, NAN), LAT0, LON0 + EAST, 4.0),
    FileItem(2, 187, (0.5, -0.25, NAN, NAN), 0.0, 0.0, 0.0),
    FileItem(2, 177, (1, 2, 0, 0), 0.0, 0.0, 0.0),
    FileItem(2, 93, (3.0, -1, -1, -1), 0.0, 0.0, 0.0),
    FileItem(6, 21, (0, 0, 0, NAN), LAT0, LON0 + EAST, 0.0),
    FileItem(2, 93, (2.0, -1, -1, -1), 0.0, 0.0, 0.0),
    FileItem(2, 400, (0, 0, 0, 0), 0.0, 0.0, 0.0),
]


class Flight:
    """The flight of :data:`MISSION` as the ground station heard it."""

    def __init__(self, g: Ground, sitl: Sitl) -> None:
        self.g, self.sitl = g, sitl
        self.start = len(g.log)

    def reached(self) -> list[tuple[float, int]]:
        return [(t, m.seq) for t, m in self.g.of("MISSION_ITEM_REACHED", self.start)]

    def first_reached(self) -> list[tuple[float, int]]:
        """Each MISSION_ITEM_REACHED once (the vehicle sends each change once)."""
        out: list[tuple[float, int]] = []
        for t, seq in self.reached():
            if not out or out[-1][1] != seq:
                out.append((t, seq))
        return out


@pytest.fixture(scope="module")
def flight() -> Iterator[Flight]:
    g = Ground()
    cfg = SitlConfig(fly="none", speed="8", gcs=[f"udpout:127.0.0.1:{g.port}"])
    with Sitl(cfg) as sitl:
        g.until(lambda: g.hb is not None, 30.0, "HEARTBEAT")
        g.conn.target_system, g.conn.target_component = 1, 1
        upload_mission(g.conn, MISSION)
        g.ready()
        f = Flight(g, sitl)
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert g.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
        g.until(lambda: any(seq == 8 for _, seq in f.reached()), 180.0, "item 8 reached")
        g.until(lambda: not g.armed, 10.0, "disarm", wall_min_s=3.0)  # HEARTBEAT: 1 Hz wall
        g.pump(0.5)
        yield f
    g.close()


def test_every_item_reached_in_flight_order(flight: Flight) -> None:
    order = [seq for _, seq in flight.first_reached()]
    assert order == [0, 1, 2, 3, 1, 2, 3, 1, 2, 3, 5, 6, 7, 8], (order, flight.g.texts)


def test_mission_current_follows_the_jump(flight: Flight) -> None:
    seqs = [m.seq for _, m in flight.g.of("MISSION_CURRENT", flight.start)]
    changes = [s for i, s in enumerate(seqs) if i == 0 or s != seqs[i - 1]]
    # after item 3 the current item is the jump's target, twice; then past the jump
    assert changes[:9] == [0, 1, 2, 3, 1, 2, 3, 1, 2], changes
    assert changes[9:] == [3, 5, 6, 7, 8], changes
    last = flight.g.of("MISSION_CURRENT")[-1][1]
    assert last.seq == 8 and last.mission_state == M.MISSION_STATE_COMPLETE


def test_amsl_frame_flies_at_height_above_home(flight: Flight) -> None:
    times = [t for t, seq in flight.first_reached() if seq == 1]
    alts = [m.relative_alt / 1000.0 for t, m in flight.g.of("GLOBAL_POSITION_INT", flight.start)
            if any(abs(t - tr) <= 0.3 for tr in times)]  # fmt: skip
    assert alts, "no position near item 1"
    assert all(abs(a - 4.0) < 1.0 for a in alts), alts  # 4 m up, not 488 + 4 m


def test_nav_delay_waits_its_time(flight: Flight) -> None:
    reached = flight.first_reached()
    t3 = [t for t, seq in reached if seq == 3][-1]
    t5 = next(t for t, seq in reached if seq == 5)
    assert 3.0 - 0.3 <= t5 - t3 <= 4.5, (t3, t5)


def test_arm_disarm_item_disarms_on_the_ground(flight: Flight) -> None:
    reached = flight.first_reached()
    t_land = next(t for t, seq in reached if seq == 6)
    t_disarm = next(t for t, seq in reached if seq == 8)
    assert t_disarm - t_land >= 2.0 - 0.3, (t_land, t_disarm)  # the ground delay first
    assert any("item 8: disarmed" in t for t in flight.g.texts), flight.g.texts
    assert not flight.g.armed


def test_set_actuator_reported(flight: Flight) -> None:
    g = flight.g
    t3 = next(t for t, seq in flight.first_reached() if seq == 3)
    before = [m for t, m in g.of("ACTUATOR_OUTPUT_STATUS", flight.start) if t < t3 - 0.5]
    after = [m for t, m in g.of("ACTUATOR_OUTPUT_STATUS", flight.start) if t > t3 + 0.5]
    assert before and after
    assert before[-1].actuator[4] == 0.0 and before[-1].active == 10
    assert after[-1].actuator[4] == pytest.approx(0.5) and after[-1].actuator[5] == -0.25
    # as a command, on the ground: output 7 set; a set index other than 0 refused
    assert g.command(M.MAV_CMD_DO_SET_ACTUATOR, NAN, NAN, 0.75) == M.MAV_RESULT_ACCEPTED
    assert g.command(M.MAV_CMD_DO_SET_ACTUATOR, 0.1, 0, 0, 0, 0, 0, 1) == M.MAV_RESULT_DENIED
    n = len(g.log)
    g.until(lambda: len(g.of("ACTUATOR_OUTPUT_STATUS", n)) >= 1, 3.0, "ACTUATOR_OUTPUT_STATUS")
    out = g.of("ACTUATOR_OUTPUT_STATUS", n)[-1][1].actuator
    assert (out[4], out[5], out[6]) == (0.5, -0.25, 0.75)


def test_set_current_onto_a_jump_goes_to_its_target(flight: Flight) -> None:
    g = flight.g
    n = len(g.log)
    g.conn.mav.mission_set_current_send(1, 1, 4)  # the DO_JUMP
    g.until(lambda: any(m.seq != 8 for _, m in g.of("MISSION_CURRENT", n)), 3.0, "new current")
    assert next(m.seq for _, m in g.of("MISSION_CURRENT", n) if m.seq != 8) == 1
