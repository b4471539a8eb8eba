"""The paper's references (Table 7, Table 9) and our feasible variants, by name.

All positions are the paper's (x, y, z) read as ENU metres from home.

- ``T1``  straight then turn, as printed: x = t, y = 0, z = 5 for 0-5 s; then
  x = 5 + 5 sin(0.8 pi (t-5)), y = 5 cos(0.8 pi (t-5)), z = 5 + 2 (t-5) to 10 s.
  It jumps 5 m in y at t = 5 s and its turn needs 5 (0.8 pi)^2 = 31.6 m/s^2
  of centripetal acceleration (about 125 N of thrust, over the 80 N limit).
- ``T2``  S-shape: x = 10 sin(0.4 t), y = 8 cos(0.3 t), z = 5 + 0.5 t.
- ``T3``  the T1 path; the scenario adds the lateral gust (``sim.wind``).
- ``T4``  figure eight: x = 6 sin(0.3 t), y = 4 sin(0.6 t), z = 6.
- ``T1F`` / ``T3F`` (ours) a feasible T1: the same straight segment, then a
  right turn that starts where the straight ends (no jump) and whose turn rate,
  speed and climb rate ramp smoothly (2 s quintic) to 1.4 rad/s, 7 m/s and
  2 m/s: centripetal acceleration reaches g (kappa_bar = 1) on a 5 m radius.
- ``BRAKE`` (ours, after Table 9) straight east at 6 m/s for 0-4 s; 4-6 s
  emergency manoeuvre: turn 90 deg left, brake to 3 m/s and climb 2 m
  (2 s quintic each); 6-10 s straight north at 3 m/s. The noise of Table 9
  acts on what the supervisor measures, not on this path (see the scenario).

Durations: T1/T3/BRAKE 10 s as printed; T2 and T4 are not given, we fly one
period of their slowest term, 2 pi / 0.3 = 20.94 s.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from mavcontract.trajectory.base import Trajectory
from mavcontract.trajectory.paths import Piecewise, ProfilePath, SinusoidAxis, SinusoidPath
from mavcontract.trajectory.profiles import Blend, Integral, Step

__all__ = ["TRAJECTORIES", "make_trajectory"]

_SLOW_PERIOD_S = 2.0 * math.pi / 0.3
_HALF_PI = 0.5 * math.pi


def _t1(name: str = "T1", note: str = "") -> Trajectory:
    straight = SinusoidPath(SinusoidAxis(rate=1.0), SinusoidAxis(), SinusoidAxis(offset=5.0))
    om = 0.8 * math.pi
    turn = SinusoidPath(
        SinusoidAxis(offset=5.0, terms=((5.0, om, 0.0),)),
        SinusoidAxis(terms=((5.0, om, _HALF_PI),)),
        SinusoidAxis(offset=5.0, rate=2.0),
    )
    return Piecewise(
        name, "Table 7 straight-then-turn, as printed" + note, 10.0, [(0.0, straight), (5.0, turn)]
    )


def _t2() -> Trajectory:
    path = SinusoidPath(
        SinusoidAxis(terms=((10.0, 0.4, 0.0),)),
        SinusoidAxis(terms=((8.0, 0.3, _HALF_PI),)),
        SinusoidAxis(offset=5.0, rate=0.5),
    )
    return Piecewise("T2", "Table 7 high-speed S-shape", _SLOW_PERIOD_S, [(0.0, path)])


def _t4() -> Trajectory:
    path = SinusoidPath(
        SinusoidAxis(terms=((6.0, 0.3, 0.0),)),
        SinusoidAxis(terms=((4.0, 0.6, 0.0),)),
        SinusoidAxis(offset=6.0),
    )
    return Piecewise("T4", "Table 7 figure eight", _SLOW_PERIOD_S, [(0.0, path)])


def _t1_feasible(name: str = "T1F", note: str = "") -> Trajectory:
    ramp = 2.0
    radius = 5.0
    v_turn = math.sqrt(9.8 * radius)  # centripetal acceleration g on the 5 m radius
    omega = v_turn / radius
    return ProfilePath(
        name,
        "feasible T1 (ours): continuous, turn ramps to 1 g centripetal" + note,
        10.0,
        start_xy=(0.0, 0.0),
        speed=Blend(1.0, (Step(5.0, ramp, v_turn - 1.0),)),
        heading=Integral(0.0, Blend(0.0, (Step(5.0, ramp, -omega),))),
        z=Integral(5.0, Blend(0.0, (Step(5.0, ramp, 2.0),))),
    )


def _brake() -> Trajectory:
    return ProfilePath(
        "BRAKE",
        "Table 9 emergency manoeuvre (ours): 90 deg turn, brake 6->3 m/s, climb 2 m",
        10.0,
        start_xy=(0.0, 0.0),
        speed=Blend(6.0, (Step(4.0, 2.0, -3.0),)),
        heading=Blend(0.0, (Step(4.0, 2.0, _HALF_PI),)),
        z=Blend(5.0, (Step(4.0, 2.0, 2.0),)),
    )


TRAJECTORIES: dict[str, Callable[[], Trajectory]] = {
    "T1": _t1,
    "T2": _t2,
    "T3": lambda: _t1("T3", " (gust added by the scenario)"),
    "T4": _t4,
    "T1F": _t1_feasible,
    "T3F": lambda: _t1_feasible("T3F", " (gust added by the scenario)"),
    "BRAKE": _brake,
}


def make_trajectory(name: str) -> Trajectory:
    """A new trajectory by name; ``KeyError`` names the valid choices."""
    try:
        factory = TRAJECTORIES[name.upper()]
    except KeyError:
        raise KeyError(
            f"unknown trajectory {name!r}; choose one of {', '.join(TRAJECTORIES)}"
        ) from None
    return factory()
