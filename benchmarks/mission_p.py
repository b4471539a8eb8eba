"""What the supervisor's proactive index P does on the reference a mission is flown on.

For each named mission (as ``gcs fly NAME`` uploads it: ``make_mission``), the
vehicle's own flight manager (built by the autopilot core, so with the
vehicle's acceleration and jerk limits) plans it from the ground at home; P
is then computed from that reference alone, sampled at the control period, as
the supervisor computes it. Printed per mission: the plan's duration, the
largest P and when, how long P stays above P_th, the largest acceleration and
jerk of the reference, the fastest any leg is flown against its set speed (the
DO_CHANGE_SPEED speed in force for it: ``v/set``, the worst leg, 0-based among the
legs the manager planned, the climb from the ground first), and what the planner
said it slowed. No vehicle, no estimator: this is the reference, not a flight.

    python benchmarks/mission_p.py [T1 T2 T4 T3 BRAKE]
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

import autopilot.flight.manager as manager_module
from autopilot.control.types import State
from autopilot.core import Autopilot
from autopilot.flight.manager import MissionStep
from autopilot.flight.modes import Request
from autopilot.flight.planner import MissionPlan
from autopilot.supervisor import ProactiveIndex, Variant
from gcs.missionfile import make_mission
from mavcontract.geodesy import geodetic_to_ned
from mavcontract.presets import NOISE_PRESETS, Home, get_preset

KINDS = {22: "takeoff", 16: "waypoint", 21: "land", 178: "speed"}


def steps_of(name: str, home: Home) -> list[MissionStep]:
    out = []
    for i, it in enumerate(make_mission(name, home=home).items):
        kind = KINDS[it.command]
        point = None if kind == "speed" else geodetic_to_ned(it.lat, it.lon, home.alt_m + it.alt,
                                                              home)  # fmt: skip
        out.append(MissionStep(kind, i, point, it.params[1] if kind == "speed" else 0.0))
    return out


def fastest_over_set(plan: MissionPlan, speeds: list[float]) -> tuple[float, int]:
    """The largest ratio of the reference's speed between given points i and i + 1
    (sampled every 1 ms) to leg i's set speed, and that leg."""
    ratios = []
    for i, speed in enumerate(speeds):
        t = np.arange(plan.times[i], plan.times[i + 1] + 1e-3, 1e-3)
        ratios.append(np.linalg.norm(plan.sample(t, 1), axis=1).max() / speed)
    return max(ratios), int(np.argmax(ratios))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", default=["T1", "T2", "T4", "T3", "BRAKE"])
    args = ap.parse_args()
    asked: list[list[float]] = []  # the leg speeds the manager plans with, as it asks
    plan_mission = manager_module.plan_mission

    def recording(
        points: list[np.ndarray], speeds: list[float], *rest: Any, **kw: Any
    ) -> MissionPlan:
        asked.append(list(speeds))
        return plan_mission(points, speeds, *rest, **kw)

    manager_module.plan_mission = recording
    preset = get_preset("paper")
    home = Home()
    ts = preset.sim.ts_s
    p_th = preset.supervisor.p_th
    print(f"P_th {p_th:g}; reference sampled every {ts:g} s")
    for name in args.names:
        core = Autopilot(preset, Variant.DUAL, None, NOISE_PRESETS["mems"])
        manager = core.manager
        assert manager is not None
        manager.mission = steps_of(name, home)
        ground = State.of([0.0, 0.0, 0.0], [0.0] * 3, [0.0, 0.0, 0.0, 1.0], [0.0] * 3)
        why = manager.request(Request.MISSION, 0.0, ground)
        if why is not None:
            print(f"{name}: refused: {why}")
            continue
        _, report = manager.reference(0.0, ground)
        plan = manager._plan  # the mission's plan, as flown
        t = np.arange(0.0, plan.duration_s, ts)  # type: ignore[union-attr]
        x = plan.sample(t)  # type: ignore[union-attr]
        acc = np.linalg.norm(plan.sample(t, 2), axis=1)  # type: ignore[union-attr]
        jerk = np.linalg.norm(plan.sample(t, 3), axis=1)  # type: ignore[union-attr]
        index = ProactiveIndex(preset.supervisor, ts, preset.vehicle.gravity_m_s2)
        p = np.array([index.update(xx) for xx in x])
        ratio, leg = fastest_over_set(plan, asked[-1])  # type: ignore[arg-type]
        print(f"{name:6s} {plan.duration_s:5.1f} s  P max {p.max():.2f} at {t[p.argmax()]:5.2f} s"  # type: ignore[union-attr]
              f"  P > P_th {np.sum(p > p_th) * ts:4.2f} s  |a| max {acc.max():4.1f} m/s^2"
              f"  |j| max {jerk.max():5.1f} m/s^3  v/set {ratio:5.2f} (leg {leg})"
              f"  {'; '.join(report.notes)}")  # fmt: skip


if __name__ == "__main__":
    main()
