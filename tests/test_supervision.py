"""``gcs fly`` and ``gcs sitl`` watch their two SITL children: a crash of either (kill -9)
ends the command with exit 1, naming the process and its exit code, and stops the
other; a paused autopilot (SIGSTOP, as a busy machine does) is waited for and the
flight completes. Real processes on 127.0.0.1, free ports."""

from __future__ import annotations

import os
import signal
import time

import pytest
from sitl_procs import GCS, Command, gone, pause

ROLES = {"sim.cli": "the vehicle (sim serve)", "autopilot.cli": "the autopilot (autopilot serve)"}
OTHER = {"sim.cli": "autopilot.cli", "autopilot.cli": "sim.cli"}


@pytest.mark.parametrize("victim", ["sim.cli", "autopilot.cli"])
def test_gcs_fly_names_a_killed_child_and_stops_the_other(victim: str, tmp_path: object) -> None:
    run = Command([*GCS, "fly", "T2", "--tlog", f"{tmp_path}/t2.tlog", "--speed", "4"])
    try:
        assert run.wait_line("armed, AUTO.MISSION", timeout_s=240), run.output
        other = run.child(OTHER[victim])
        time.sleep(0.5)  # in flight
        os.kill(run.child(victim), signal.SIGKILL)
        code = run.wait(timeout_s=60)  # it ends (no hang on the survivor's heartbeats)
    finally:
        run.stop()
    assert code == 1, run.output
    assert f"{ROLES[victim]} exited with code -9" in run.output
    assert gone(other), "the other SITL process was left running"
    assert "Traceback" not in run.output


@pytest.mark.parametrize("victim", ["sim.cli", "autopilot.cli"])
def test_gcs_sitl_names_a_killed_child_and_stops_the_other(victim: str) -> None:
    run = Command([*GCS, "sitl", "--fly", "T2", "--speed", "1", "--sim-port", "0", "--no-tlog"])
    try:
        assert run.wait_line("autopilot: flying T2", timeout_s=240), run.output
        other = run.child(OTHER[victim])
        os.kill(run.child(victim), signal.SIGKILL)
        code = run.wait(timeout_s=60)
    finally:
        run.stop()
    assert code == 1, run.output
    assert f"{ROLES[victim]} exited with code -9" in run.output
    assert gone(other), "the other SITL process was left running"


def test_gcs_fly_at_max_speed_waits_for_a_paused_autopilot(tmp_path: object) -> None:
    run = Command([*GCS, "fly", "T1", "--tlog", f"{tmp_path}/t1.tlog"])
    try:
        assert run.wait_line("armed, AUTO.MISSION", timeout_s=240), run.output
        autopilot = run.child("autopilot.cli")
        assert not gone(autopilot, timeout_s=0.0), "the flight ended before the pause"
        pause(autopilot, 1.5)  # 45 s of flight at 30x: far beyond a resend
        code = run.wait(timeout_s=240)
    finally:
        run.stop()
    assert code == 0, run.output
    assert "completed:" in run.output
