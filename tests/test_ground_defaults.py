"""What a PX4/ArduPilot SITL user expects of ``gcs sitl`` and ``gcs fly`` (issue 14, items
1 and 2): ``gcs sitl`` waits on the ground until SIGINT/SIGTERM; ``gcs fly`` takes every
SITL option and flies a mission file where its planned home is, or at ``--home``."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest
from pymavlink import mavutil

from gcs.missionfile import DO_CHANGE_SPEED, MissionFile, make_mission, read, write
from mavcontract.presets import Home
from tests.sitl_procs import GCS, Command, gone

#: a place far from PX4's default home (Canberra, ArduPilot's SITL home)
ELSEWHERE = (-35.363261, 149.165230, 584.0)
INSTANCE = 7  # ground links to 14550 (sent, never bound here) and 14547 (bound by the test)
ALIGNED_S = 60.0  # sim seconds on the ground: longer than any scripted flight would take


def _ground_link(port: int) -> mavutil.mavfile:
    return mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=250)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_gcs_sitl_waits_on_the_ground_until_a_signal(sig: signal.Signals) -> None:
    from mavcontract.instances import api_port, system_id

    link = _ground_link(api_port(INSTANCE))
    run = Command([*GCS, "sitl", "--instance", str(INSTANCE), "--sim-port", "0",
                   "--speed", "max", "--no-tlog"])  # fmt: skip
    try:
        assert run.wait_line("waits on the ground", 300), run.output
        children = [run.child("sim.cli"), run.child("autopilot.cli")]
        boot_ms, armed, rel_alt_mm = 0, False, None
        while boot_ms < ALIGNED_S * 1000:  # autopilot time, not the wall's
            m = link.recv_match(type=["GLOBAL_POSITION_INT", "HEARTBEAT"], blocking=True,
                                timeout=30)  # fmt: skip
            assert m is not None, "the SITL went silent:\n" + run.output
            if m.get_srcSystem() != system_id(INSTANCE):  # another vehicle on this machine
                continue
            if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                armed = armed or bool(m.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            elif m.get_type() == "GLOBAL_POSITION_INT":
                boot_ms, rel_alt_mm = m.time_boot_ms, m.relative_alt
        assert run.proc.poll() is None, run.output  # no --duration: it keeps running
        assert not armed and rel_alt_mm is not None and abs(rel_alt_mm) < 500
        run.proc.send_signal(sig)
        assert run.wait(60) == 0, run.output
        assert all(gone(pid) for pid in children), run.output
        assert "stopping the SITL" in run.output and "Traceback" not in run.output
    finally:
        run.stop()
        link.close()


def _positions(tlog: Path) -> list[tuple[float, float]]:
    log = mavutil.mavlink_connection(str(tlog))
    out = []
    while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        out.append((m.lat * 1e-7, m.lon * 1e-7))
    return out


def _fly(args: list[str], tlog: Path) -> dict[str, object]:
    run = Command([*GCS, "fly", *args, "--json", "--tlog", str(tlog)])
    try:
        code = run.wait(400)
    finally:
        run.stop()
    assert code == 0, run.output[-3000:]
    summary = json.loads(run.lines[-1])
    assert summary["completed"], summary
    return summary


def _legacy(mission: MissionFile, path: Path) -> None:
    """A WPL as we wrote it before the home line: the takeoff at line 0, no planned home."""
    rows = ["QGC WPL 110"]
    for seq, it in enumerate(mission.items):
        p = "\t".join(f"{v:.8g}" for v in it.params)
        rows.append(f"{seq}\t{int(seq == 0)}\t{it.frame}\t{it.command}\t{p}\t{it.lat:.10f}\t"
                    f"{it.lon:.10f}\t{it.alt:.6f}\t{it.autocontinue}")  # fmt: skip
    path.write_text("\n".join(rows) + "\n")


def test_a_mission_made_elsewhere_flies_at_home_given(tmp_path: Path) -> None:
    """A file without a planned home, made in Canberra, flown with --home at PX4's home:
    moved about its takeoff point, flown there."""
    made = make_mission("T1F", home=Home(*ELSEWHERE))
    path = tmp_path / "canberra.waypoints"
    _legacy(made, path)
    assert read(path).home is None and read(path).items[0].command == 22
    home = Home()
    _fly([str(path), "--home", f"{home.lat_deg},{home.lon_deg},{home.alt_m}",
          "--preset", "PAPER", "--noise", "MEMS"], tmp_path / "moved.tlog")  # fmt: skip
    track = _positions(tmp_path / "moved.tlog")
    assert track and all(abs(lat - home.lat_deg) < 0.01 and abs(lon - home.lon_deg) < 0.01
                         for lat, lon in track)  # fmt: skip


def test_a_planned_home_is_where_the_sitl_starts(tmp_path: Path) -> None:
    """A file with a planned home (WPL line 0) far from PX4's flies there without --home
    (at PX4's default home the vehicle would refuse it: first waypoint too far)."""
    path = tmp_path / "canberra.waypoints"
    write(path, make_mission("T1F", home=Home(*ELSEWHERE)))
    planned = read(path)
    assert planned.home == pytest.approx(ELSEWHERE)
    summary = _fly([str(path)], tmp_path / "there.tlog")
    # --json names both counts: every item, and the navigation items MISSION_ITEM_REACHED counts
    nav = [it for it in planned.items if it.command != DO_CHANGE_SPEED]
    assert summary["items"] == len(planned.items) and summary["nav_items"] == len(nav)
    assert summary["reached"] == len(nav) < len(planned.items)
    track = _positions(tmp_path / "there.tlog")
    assert track and all(abs(lat - ELSEWHERE[0]) < 0.01 and abs(lon - ELSEWHERE[1]) < 0.01
                         for lat, lon in track)  # fmt: skip
