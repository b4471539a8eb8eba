"""The gcs CLI: mission files (make, read, write), upload/download to the SITL, bad input."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
from pymavlink import mavutil, mavwp

from gcs.missionfile import MissionFileError, make_mission, read, write
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import Home

ROOT = Path(__file__).resolve().parents[1]
GCS = [sys.executable, "-m", "gcs.cli"]


def _gcs(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=timeout)


@pytest.mark.parametrize("name", ["T1", "T2", "T3", "T4", "BRAKE"])
def test_committed_mission_files_are_up_to_date(name: str, tmp_path: Path) -> None:
    out = tmp_path / f"{name}.waypoints"
    write(out, make_mission(name))
    assert out.read_bytes() == (ROOT / "mission_files" / f"{name}.waypoints").read_bytes(), (
        f"regenerate with: gcs mission make {name} mission_files/{name}.waypoints"
    )


def test_our_wpl_loads_in_mavwp_and_theirs_in_ours(tmp_path: Path) -> None:
    ours = read(ROOT / "mission_files" / "T4.waypoints")
    loader = mavwp.MAVWPLoader()
    # mavwp reads line 0 (our planned home) as item 0, as ArduPilot tools do
    assert loader.load(str(ROOT / "mission_files" / "T4.waypoints")) == len(ours.items) + 1
    home = loader.wp(0)
    assert (home.seq, home.frame, home.command) == (0, 0, 16)
    assert (home.x, home.y, home.z) == pytest.approx(ours.home)
    for k, it in enumerate(ours.items, start=1):
        wp = loader.wp(k)
        assert (wp.seq, wp.command, wp.frame) == (k, it.command, it.frame)
    # a file saved by mavwp with a planned-home line first, as QGC/ArduPilot tools save it
    theirs = mavwp.MAVWPLoader()
    theirs.add(mavutil.mavlink.MAVLink_mission_item_message(
        1, 1, 0, 0, 16, 1, 1, 0, 0, 0, 0, 47.397742, 8.545594, 488.0))  # fmt: skip
    for seq in range(1, 4):
        theirs.add(mavutil.mavlink.MAVLink_mission_item_message(
            1, 1, seq, 3, 16, 0, 1, 0, 0, 0, 0, 47.3978 + seq * 1e-5, 8.5456, 10.0))  # fmt: skip
    path = tmp_path / "theirs.waypoints"
    theirs.save(str(path))
    m = read(path)
    assert m.home == pytest.approx((47.397742, 8.545594, 488.0))
    assert len(m.items) == 3 and "planned home" in m.notes[0]


def test_plan_round_trip(tmp_path: Path) -> None:
    m = make_mission("T2")
    write(tmp_path / "t2.plan", m)
    back = read(tmp_path / "t2.plan")
    assert len(back.items) == len(m.items)
    for a, b in zip(m.items, back.items, strict=True):
        assert (a.command, a.frame) == (b.command, b.frame)
        assert a.lat == pytest.approx(b.lat) and a.alt == pytest.approx(b.alt)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("QGC WPL 999\n", "header"),
        ("QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t47.1\t8.5\t5\n", ":2: 11 fields"),
        ("QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t97.1\t8.5\t5\t1\n", ":2: latitude 97.1"),
        ("QGC WPL 110\n0\t1\t3\t16\t0\t0\t0\t0\t47.1\tx\t5\t1\n", ":2: 'x' is not a number"),
        ("QGC WPL 110\n1\t1\t3\t16\t0\t0\t0\t0\t47.1\t8.5\t5\t1\n", "sequence number 1"),
    ],
)
def test_bad_files_name_file_and_line(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.waypoints"
    path.write_text(content)
    with pytest.raises(MissionFileError, match=message):
        read(path)
    out = _gcs("mission", "show", str(path))
    assert out.returncode == 2 and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and str(path) in out.stderr


def test_cli_errors(tmp_path: Path, udp_port: int) -> None:
    missing = _gcs("mission", "show", str(tmp_path / "nope.waypoints"))
    assert missing.returncode == 2 and "cannot read" in missing.stderr
    unknown = _gcs("nosuchcommand")
    assert unknown.returncode == 2 and "Traceback" not in unknown.stderr
    port = udp_port
    silent = _gcs("mission", "upload", str(ROOT / "mission_files" / "T2.waypoints"),
                  "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "1")  # fmt: skip
    assert silent.returncode == 1 and "no vehicle heartbeat" in silent.stderr
    assert "Traceback" not in silent.stderr


def test_upload_download_through_the_cli(tmp_path: Path, udp_port: int) -> None:
    port = udp_port
    cfg = SitlConfig(fly="T2", speed="1", gcs=[f"udpout:127.0.0.1:{port}"], duration_s=600.0)
    with Sitl(cfg):
        link = ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20"]
        up = _gcs("mission", "upload", str(ROOT / "mission_files" / "T4.waypoints"), *link)
        assert up.returncode == 0, up.stderr
        assert "uploaded 86 items" in up.stdout
        down = _gcs("mission", "download", str(tmp_path / "back.waypoints"), *link)
        assert down.returncode == 0, down.stderr
    sent = read(ROOT / "mission_files" / "T4.waypoints").items
    downloaded = read(tmp_path / "back.waypoints")
    home = Home()  # the SITL's: the downloaded file's planned home (line 0)
    assert downloaded.home == pytest.approx((home.lat_deg, home.lon_deg, home.alt_m), abs=1e-6)
    back = downloaded.items
    assert len(back) == len(sent)
    for a, b in zip(sent, back, strict=True):
        assert a.command == b.command and a.lat == pytest.approx(b.lat, abs=1e-7)
