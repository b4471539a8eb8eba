"""Pre-arm refusal, failsafes and persistence against the real processes over UDP, in lockstep.

A pymavlink ground station (sending GCS heartbeats like QGroundControl)
flies the SITL from the ground (``--fly none``). One test, two runs of the
autopilot on one state directory (each SITL start costs seconds):

1. links (4x real time), started on corrupt state files (reported, ignored):
   a mission that breaks MIS_DIST_WPS blocks arming (DENIED plus STATUSTEXT,
   pre-arm bit clear); no takeoff within COM_DISARM_PRFLT disarms; in
   flight, GCS heartbeats stop (return), come back (regained), then the
   vehicle process is frozen (sensor-link loss: land) and thawed.
2. restart, fence and battery (8x): the parameters and the mission of run 1
   are back; a 3 m altitude fence stops the 5 m takeoff (hold; a switch to
   MISSION is refused while it lasts); a 2 Wh pack, drained by the rotors,
   warns, returns (overriding the fence's hold), lands.

Every reaction time is sim time read from the autopilot's own lines.
"""

from __future__ import annotations

import math
import re
import signal
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink import mavutil

from gcs.link import download_mission, upload_mission
from gcs.missionfile import FileItem
from gcs.sitl import Sitl, SitlConfig

M = mavutil.mavlink
LAT0, LON0 = 47.397742, 8.545594
NAN = math.nan
SUB = {"takeoff": 2, "hold": 3, "rtl": 5, "land": 6}  # PX4 AUTO sub modes


class Ground:
    """A pymavlink ground station that keeps what it heard and sends GCS heartbeats."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190)  # fmt: skip
        self.port = self.conn.port.getsockname()[1]
        self.texts: list[str] = []
        self.heartbeats = True
        self.hb: Any = None
        self.sys_status: Any = None
        self._next_hb = 0.0

    def pump(self, timeout: float = 0.1) -> Any:
        now = time.monotonic()
        if self.heartbeats and now >= self._next_hb and self.hb is not None:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_hb = now + 0.25
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is None:
            return None
        kind = m.get_type()
        if kind == "STATUSTEXT":
            self.texts.append(m.text)
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.hb = m
        elif kind == "SYS_STATUS":
            self.sys_status = m
        return m

    def until(self, cond: Callable[[], bool], timeout: float, what: str) -> None:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if cond():
                return
            self.pump()
        raise AssertionError(f"timed out waiting for {what}; texts: {self.texts[-8:]}")

    def said(self, words: str) -> bool:
        return any(words in t for t in self.texts)

    def sub_mode(self) -> int:
        return -1 if self.hb is None else (self.hb.custom_mode >> 24) & 0xFF

    @property
    def armed(self) -> bool:
        return self.hb is not None and bool(self.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def command(self, cmd: int, *p: float) -> int:
        self.conn.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))
        end = time.monotonic() + 5
        while time.monotonic() < end:
            m = self.pump()
            if m is not None and m.get_type() == "COMMAND_ACK" and m.command == cmd:
                self.pump(0.2)  # the STATUSTEXT that explains it
                return int(m.result)
        raise AssertionError(f"no COMMAND_ACK for {cmd}")

    def set_param(self, name: str, value: float, integer: bool = False) -> None:
        ptype = M.MAV_PARAM_TYPE_INT32 if integer else M.MAV_PARAM_TYPE_REAL32
        self.conn.mav.param_set_send(1, 1, name.encode(), value, ptype)
        self.until(
            lambda: (
                self.conn.messages.get("PARAM_VALUE") is not None
                and self.conn.messages["PARAM_VALUE"].param_id == name
            ),
            5,
            f"{name} set",
        )

    def prearm_ok(self) -> bool:
        s = self.sys_status
        return s is not None and bool(s.onboard_control_sensors_health
                                      & M.MAV_SYS_STATUS_PREARM_CHECK)  # fmt: skip


@pytest.fixture
def ground() -> Iterator[Ground]:
    g = Ground()
    yield g
    g.conn.close()


@pytest.fixture
def ground2() -> Iterator[Ground]:
    g = Ground()
    yield g
    g.conn.close()


def _mission(north_m: float) -> list[FileItem]:
    lat = LAT0 + north_m / 111_120.0
    return [FileItem(3, 22, (0, 0, 0, NAN), LAT0, LON0, 5.0),
            FileItem(3, 16, (0, 0.5, 0, NAN), lat, LON0, 5.0),
            FileItem(3, 21, (0, 0, 0, NAN), lat, LON0, 0.0)]  # fmt: skip


def _drain(sitl: Sitl) -> None:
    """Read the processes' lines so far into ``sitl.text``."""
    for _ in sitl.lines(0.5):
        pass


def _sim_t(sitl: Sitl, pattern: str) -> float:
    """Sim time of the first autopilot line matching ``t=<time> s <pattern>``."""
    m = re.search(r"t=([\d.]+) s " + pattern, sitl.text("autopilot"))
    assert m is not None, f"no line {pattern!r} in:\n{sitl.text('autopilot')[-2000:]}"
    return float(m.group(1))


def test_safety_over_a_restart(tmp_path: Path, ground: Ground, ground2: Ground) -> None:
    state = tmp_path / "state"
    state.mkdir()
    (state / "params.json").write_text('{"SW_P_TH": 0.7, ')  # a write cut short
    (state / "mission.json").write_text("\x00\x00garbage")
    sent = _links_phase(ground, state)
    assert not list(state.glob("*.tmp")), "a temporary file was left behind"
    _battery_phase(ground2, state, sent)


def _links_phase(g: Ground, state: Path) -> list[Any]:
    cfg = SitlConfig(fly="none", speed="4", gcs=[f"udpout:127.0.0.1:{g.port}"], state_dir=state)
    with Sitl(cfg) as sitl:
        g.until(lambda: g.hb is not None, 30, "a heartbeat")
        assert g.said("params.json ignored") and g.said("mission.json ignored"), g.texts
        g.until(g.prearm_ok, 30, "pre-arm checks to pass")
        # an invalid mission blocks arming: DENIED, STATUSTEXT, pre-arm bit clear
        upload_mission(g.conn, _mission(500.0))
        sent = download_mission(g.conn)
        g.set_param("MIS_DIST_WPS", 100.0)
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_DENIED
        assert g.said("Preflight Fail: mission invalid"), g.texts
        assert g.said("MIS_DIST_WPS 100"), g.texts  # the rest of the reason: a second chunk
        g.until(lambda: not g.prearm_ok(), 10, "the pre-arm bit to clear")
        g.set_param("MIS_DIST_WPS", 900.0)
        g.set_param("MIS_TAKEOFF_ALT", 5.0)
        g.until(g.prearm_ok, 10, "the pre-arm bit")
        # armed on the ground without a takeoff: disarmed after COM_DISARM_PRFLT
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        g.until(lambda: g.said("auto-disarmed: no takeoff in 10 s"), 15, "auto-disarm")
        g.until(lambda: g.hb is not None and not g.armed, 5, "a disarmed heartbeat")
        # take off, then the ground station goes silent: return (then land, we are home)
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert g.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        g.until(lambda: g.sub_mode() == SUB["hold"] and g.said("mode hold"), 30, "takeoff done")
        g.heartbeats = False
        g.until(lambda: g.said("Failsafe: GCS link lost"), 15, "the GCS-loss failsafe")
        g.until(lambda: g.sub_mode() in (SUB["rtl"], SUB["land"]), 5, "RTL in the heartbeat")
        g.heartbeats = True
        g.until(lambda: g.said("GCS link regained"), 5, "link regained")
        assert sitl.wait_for("autopilot", "mode rtl", 5), sitl.text("autopilot")
        # the pilot takes over, then the vehicle process freezes: sensor-link loss
        assert g.command(M.MAV_CMD_DO_SET_MODE, 1, 4, SUB["hold"]) == M.MAV_RESULT_ACCEPTED
        g.until(lambda: g.sub_mode() == SUB["hold"], 5, "hold")
        sim = sitl.procs["sim"]
        sim.send_signal(signal.SIGSTOP)
        try:
            g.until(lambda: g.said("Failsafe: sensor link lost"), 5, "the sensor-loss failsafe")
            g.until(lambda: g.sub_mode() == SUB["land"], 3, "LAND in the heartbeat")
        finally:
            sim.send_signal(signal.SIGCONT)
        g.until(lambda: g.said("sensor link regained"), 10, "sensors back")
        g.until(lambda: not g.armed, 30, "landing and disarming")
        assert not sitl.dead(), sitl.exit_codes()
        _drain(sitl)
        t_fs = _sim_t(sitl, r"Failsafe: GCS link lost")
        silence = float(re.search(r"GCS link lost \(([\d.]+) s\)", sitl.text("autopilot")).group(1))  # type: ignore[union-attr]
        assert _sim_t(sitl, "mode rtl") == t_fs  # the mode changes on the step it triggers
        assert 10.0 <= silence < 10.0 + 1.0  # COM_DL_LOSS_T plus at most a heartbeat period
        print(f"GCS loss: silence {silence:.2f} s sim at failsafe (COM_DL_LOSS_T 10 s)")
        sensors = re.search(r"sensor link lost \(([\d.]+) s\)", sitl.text("autopilot"))
        print(f"sensor loss: detected after {sensors.group(1)} s (sim-equivalent)")  # type: ignore[union-attr]
    return sent


def _battery_phase(g: Ground, state: Path, sent: list[Any]) -> None:
    cfg = SitlConfig(fly="none", speed="8", gcs=[f"udpout:127.0.0.1:{g.port}"], battery_wh=2.0,
                     state_dir=state)  # fmt: skip
    with Sitl(cfg) as sitl:
        g.until(lambda: g.hb is not None, 30, "a heartbeat")
        # the restart kept what run 1 set and uploaded
        assert g.said("mission of 3 items restored"), g.texts
        g.conn.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
        g.until(
            lambda: (
                "PARAM_VALUE" in g.conn.messages
                and g.conn.messages["PARAM_VALUE"].param_id == "MIS_TAKEOFF_ALT"
            ),
            5,
            "the param",
        )
        assert g.conn.messages["PARAM_VALUE"].param_value == 5.0
        keys = ("seq", "frame", "command", "x", "y", "z", "param1", "param2")
        back = download_mission(g.conn)
        assert [[getattr(m, k) for k in keys] for m in back] == [
            [getattr(m, k) for k in keys] for m in sent
        ]
        g.until(g.prearm_ok, 30, "pre-arm checks to pass")
        battery = g.conn.recv_match(type="BATTERY_STATUS", blocking=True, timeout=5)
        assert battery is not None and 90 <= battery.battery_remaining <= 100
        assert g.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        # the fence goes under the 5 m takeoff once armed: set before, it would put the
        # restored 5 m mission outside the fence, which the pre-arm mission check refuses
        g.set_param("GF_MAX_VER_DIST", 3.0)  # the fence stops the climb
        assert g.command(M.MAV_CMD_NAV_TAKEOFF) == M.MAV_RESULT_ACCEPTED
        g.until(lambda: g.said("Failsafe: geofence"), 10, "the geofence failsafe")
        g.until(lambda: g.sub_mode() == SUB["hold"], 5, "HOLD at the fence")
        refused = g.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4)  # MISSION is less safe than HOLD
        assert refused == M.MAV_RESULT_TEMPORARILY_REJECTED  # never ACCEPTED, and why:
        g.until(lambda: g.said("mission refused: failsafe active (geofence)"), 5, "the refusal")
        g.until(lambda: g.said("Failsafe: battery low"), 20, "the low-battery warning")
        g.until(lambda: g.said("Failsafe: battery critical"), 10, "battery critical")
        g.until(lambda: g.said("Failsafe: battery emergency"), 10, "battery emergency")
        g.until(lambda: not g.armed, 30, "landing and disarming")
        assert g.sys_status is not None and 0 <= g.sys_status.battery_remaining < 5
        _drain(sitl)
        log = sitl.text("autopilot")
        assert log.index("mode rtl") < log.index("mode land")
        for pct, what in ((14, "low"), (6, "critical"), (4, "emergency")):
            crossed = re.search(rf"battery {pct} % at t=([\d.]+) s", sitl.text("sim"))
            assert crossed is not None, sitl.text("sim")
            delay = _sim_t(sitl, f"Failsafe: battery {what}") - float(crossed.group(1))
            assert 0.0 <= delay <= 0.1 + 0.02  # BATTERY_STATUS every 0.1 s
            print(f"battery {what}: failsafe {delay:.2f} s sim after the pack crossed {pct + 1} %")
