"""MAVProxy, headless, as a user drives it: wp load / wp list, param set / show, mode, arm."""

from __future__ import annotations

import json
import queue
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from gcs.missionfile import read
from gcs.sitl import Sitl, SitlConfig

ROOT = Path(__file__).resolve().parents[1]
MAVPROXY = shutil.which("mavproxy.py") or str(Path(sys.executable).parent / "mavproxy.py")
pytestmark = pytest.mark.skipif(not Path(MAVPROXY).exists(), reason="MAVProxy not installed")


class _Console:
    """MAVProxy with stdin commands and its output read line by line."""

    def __init__(self, port: int, cwd: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, MAVPROXY, f"--master=udpin:127.0.0.1:{port}", "--nowait"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            cwd=cwd,
            bufsize=1,
        )
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.put(line)

    def send(self, command: str) -> None:
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()

    def expect(self, text: str, timeout: float = 30.0) -> str:
        end = time.monotonic() + timeout
        for line in self.seen:
            if text in line:
                self.seen.remove(line)
                return line
        while time.monotonic() < end:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if text in line:
                return line
            self.seen.append(line)
        raise AssertionError(f"MAVProxy never printed {text!r}; it printed:\n" + "".join(self.seen))

    def close(self) -> None:
        self.proc.kill()
        self.proc.wait(timeout=10)


def test_mavproxy_session(tmp_path: Path, udp_port: int) -> None:
    port = udp_port
    wp = mavwp.MAVWPLoader()
    for seq in range(5):
        cmd = 22 if seq == 0 else 16
        lat = 47.397742 + 1e-5 * seq
        item = mavutil.mavlink.MAVLink_mission_item_message(
            1, 1, seq, 3, cmd, 0, 1, 0, 0, 0, 0, lat, 8.545594, 5.0
        )
        wp.add(item)
    mission = tmp_path / "m.waypoints"
    wp.save(str(mission))
    cfg = SitlConfig(fly="T2", speed="1", gcs=[f"udpout:127.0.0.1:{port}"], duration_s=600.0)
    with Sitl(cfg):
        mp = _Console(port, tmp_path)
        try:
            mp.expect("Detected vehicle 1:1")
            mp.expect("Mode MISSION")  # PX4 AUTO.MISSION decoded once it flies its reference
            mp.expect("Received", timeout=60)  # "Received N parameters"
            mp.send(f"wp load {mission}")
            mp.expect("Sent all 5 waypoints")
            mp.expect("ACCEPTED")
            mp.send("wp list")
            mp.expect("Requesting 5 waypoints")
            # a file written by `gcs mission make` loads too: MAVProxy sends its planned
            # home (line 0) and the 86 items; the vehicle keeps exactly the 86 flyable ones
            mp.send(f"wp load {ROOT / 'mission_files' / 'T4.waypoints'}")
            mp.expect("Sent all 87 waypoints")
            mp.expect("mission of 86 items accepted")
            mp.send("wp list")
            mp.expect("Requesting 86 waypoints")
            saved = tmp_path / "back.waypoints"
            mp.send(f"wp save {saved}")
            mp.expect("Saved 86 waypoints")
            back = mavwp.MAVWPLoader()
            assert back.load(str(saved)) == 86
            flyable = read(ROOT / "mission_files" / "T4.waypoints").items
            for seq, it in enumerate(flyable):
                wp = back.wp(seq)
                assert (wp.seq, wp.command, wp.frame) == (seq, it.command, it.frame)
                assert (wp.x, wp.y, wp.z) == pytest.approx((it.lat, it.lon, it.alt), abs=1e-6)
            mp.send("param set SW_REARM 2.5")
            time.sleep(1.0)
            mp.send("param show SW_REARM")
            assert "2.5" in mp.expect("SW_REARM")
            mp.send("mode")
            mp.expect("Available modes")
            mp.send("arm throttle")
            mp.expect("COMPONENT_ARM_DISARM: ACCEPTED")
            time.sleep(1.5)  # MAVProxy's log writer flushes about once a second
        finally:
            mp.close()
    # the tlog MAVProxy wrote of this session reads back in `gcs replay`
    tlog = tmp_path / "mav.tlog"
    assert tlog.stat().st_size > 10_000
    replay = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "replay", str(tlog), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert replay.returncode == 0, replay.stderr
    summary = json.loads(replay.stdout.strip().splitlines()[-1])
    # the vehicle streams position and reference at 1 Hz by default: MAVProxy logged them
    assert summary["duration_s"] > 5.0 and summary["rmse_m"] is not None, summary
    assert "Traceback" not in replay.stderr


def test_mavproxy_names_the_ground_mode_and_sees_no_fence_breach(
    tmp_path: Path, udp_port: int
) -> None:
    """On the ground the vehicle is in AUTO.LOITER (QGC's "Hold", MAVProxy's LOITER: both
    name it, AUTO.READY MAVProxy does not), and SYS_STATUS carries the geofence bits
    present, enabled and healthy, so MAVProxy's fence module reports no breach."""
    cfg = SitlConfig(fly="none", speed="1", gcs=[f"udpout:127.0.0.1:{udp_port}"],
                     duration_s=600.0)  # fmt: skip
    with Sitl(cfg):
        mp = _Console(udp_port, tmp_path)
        try:
            mp.expect("Detected vehicle 1:1")
            mp.expect("Mode LOITER")
            mp.expect("Received", timeout=60)  # parameters: SYS_STATUS has come many times
            mp.send("status SYS_STATUS")
            status = mp.expect("onboard_control_sensors_health")
        finally:
            mp.close()
    said = "".join(mp.seen)
    assert "UNKNOWN" not in said and "fence breach" not in said, said
    geofence = mavutil.mavlink.MAV_SYS_STATUS_GEOFENCE
    health = int(status.split("onboard_control_sensors_health")[1].split()[1].strip(":,"))
    assert health & geofence, status
