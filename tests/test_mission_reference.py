"""Mission -> reference: a dense T1-T4 mission file rebuilds the analytic reference.

Stated bound: between 2 s after the start and 2 s before the end, the
reference rebuilt from ``mission_files/{T2,T4,BRAKE}.waypoints`` (waypoints
every 0.5 s, speed items) is within 5 cm of the analytic one and its
proactive index P within 0.1 (P_th is 0.65; 0.15 for BRAKE, whose turn starts
with a jerk step of about 70 m/s^3 that a per-leg quintic, at rest in the new
directions at the turn's first waypoint, does not anticipate as a spline
through all the points did), once the rebuilt one's lead-in is allowed for
(it starts from rest, so its first leg takes 1.875 x as long: 0.44 s later).
The printed T1 cannot be rebuilt (it jumps 5 m) and asks for more
acceleration than the airframe has: the planner slows it and says by how much.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.flight.manager import FlightManager, MissionStep
from autopilot.flight.planner import MissionPlan, plan_mission
from autopilot.supervisor import ProactiveIndex
from gcs.missionfile import read
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.presets import Home, SupervisorParams
from mavcontract.trajectory import make_trajectory

ROOT = Path(__file__).resolve().parents[1]
STEP = 0.5
LEAD_IN = 0.875 * STEP  # the first leg's stretch for a start at rest


def _plan(name: str, max_accel: float = 1e9) -> MissionPlan:
    home = Home()
    points, speeds, speed = [], [], 5.0
    for it in read(ROOT / "mission_files" / f"{name}.waypoints").items:
        if it.command == 178:
            speed = it.params[1]
        elif it.command == 16:
            points.append(geodetic_to_ned(it.lat, it.lon, home.alt_m + it.alt, home))
            speeds.append(speed)
    return plan_mission(points, speeds[1:], max_accel)


def _p(xs: np.ndarray) -> np.ndarray:
    idx = ProactiveIndex(SupervisorParams(), 0.01, 9.8)
    return np.array([idx.update(x) for x in xs])


@pytest.mark.parametrize(("name", "p_tol"), [("T2", 0.1), ("T4", 0.1), ("BRAKE", 0.15)])
def test_dense_mission_rebuilds_the_reference(name: str, p_tol: float) -> None:
    plan = _plan(name)
    traj = make_trajectory(name)
    t = np.arange(0.0, plan.duration_s, 0.01)
    rebuilt = np.array([plan.at(tt).x for tt in t])
    analytic = traj.grid(np.clip(t + STEP - LEAD_IN, 0.0, traj.duration_s)).x
    mid = (t > 2.0) & (t < plan.duration_s - 2.0)
    err = np.linalg.norm(rebuilt - analytic, axis=1)
    assert err[mid].max() < 0.05
    assert np.abs(_p(rebuilt) - _p(analytic))[mid].max() < p_tol


def test_printed_t1_is_slowed_and_says_so() -> None:
    plan = _plan("T1", max_accel=9.3)
    assert plan.slowed_by > 1.2  # its turn needs ~31.6 m/s^2
    manager = FlightManager(2.5, 5.0, 9.3)
    home = Home()
    steps = []
    for i, it in enumerate(read(ROOT / "mission_files" / "T1.waypoints").items):
        kind = {22: "takeoff", 16: "waypoint", 21: "land", 178: "speed"}[it.command]
        point = (
            None if kind == "speed" else geodetic_to_ned(it.lat, it.lon, home.alt_m + it.alt, home)
        )
        steps.append(MissionStep(kind, i, point, it.params[1] if kind == "speed" else 0.0))
    manager.mission = steps
    from autopilot.control.types import State
    from autopilot.flight.modes import Request

    ground = State.of([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    assert manager.request(Request.MISSION, 0.0, ground) is None
    _, report = manager.reference(0.01, ground)
    assert any("slowed" in note for note in report.notes)
