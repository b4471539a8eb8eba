"""Pre-arm checks: a table of pure functions of what the autopilot knows now.

Each check reads an :class:`ArmState` and returns None (pass) or the reason
arming is refused, which the ground station sees as a COMMAND_ACK DENIED plus
a STATUSTEXT "Preflight Fail: <reason>" (and as the SYS_STATUS pre-arm bit).
The checks run in table order; the first failure is the one reported.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from autopilot.safety.sensor_data import KINDS

__all__ = ["CHECKS", "ArmState", "failures", "first_failure"]


@dataclass(frozen=True)
class ArmState:
    """The facts the checks read (from the estimator, the HIL link and the mission)."""

    sensors_up: bool  # HIL_SENSOR arriving (the sim link is up)
    aligned: bool  # the estimator has aligned
    converged: bool  # its attitude sigma is under the converged threshold
    worst_ratio: float  # largest innovation test ratio of the aiding sensors (d^2 / gate)
    ratio_limit: float  # FS_EKF_RATIO
    gps_fix: int  # HIL_GPS fix_type (3 = 3D)
    mission_problem: str | None  # why the stored mission cannot be flown, or None
    battery: float | None  # charge fraction, None if no BATTERY_STATUS yet
    battery_low: float  # BAT_LOW_THR
    missing: tuple[str, ...] = ()  # sensors that stopped reporting (sensor_data.KINDS keys)
    stuck: tuple[str, ...] = ()  # of those, the ones found stuck (reporting a frozen value)


def _sim_link(s: ArmState) -> str | None:
    return None if s.sensors_up else "no sensor data (sim link down)"


def _aligned(s: ArmState) -> str | None:
    return None if s.aligned else "estimator not aligned"


def _converged(s: ArmState) -> str | None:
    return None if s.converged else "estimator not converged"


def _innovations(s: ArmState) -> str | None:
    if math.isfinite(s.worst_ratio) and s.worst_ratio <= s.ratio_limit:
        return None
    return f"estimator unhealthy: test ratio {s.worst_ratio:.2f}"


def _sensor_data(s: ArmState) -> str | None:
    if not s.missing:
        return None
    stuck = [f"{KINDS[k]} stuck" for k in s.missing if k in s.stuck]
    silent = [KINDS[k] for k in s.missing if k not in s.stuck]
    return ", ".join(stuck + (["no " + ", ".join(silent) + " data"] if silent else []))


def _gps(s: ArmState) -> str | None:
    return None if s.gps_fix >= 3 else f"no 3D GPS fix (fix type {s.gps_fix})"


def _mission(s: ArmState) -> str | None:
    return None if s.mission_problem is None else f"mission invalid: {s.mission_problem}"


def _battery(s: ArmState) -> str | None:
    if s.battery is None or not math.isfinite(s.battery):
        return "no battery status"
    if s.battery < s.battery_low:
        return f"battery low ({100 * s.battery:.0f} %)"
    return None


#: (name, check) in the order they are reported
CHECKS: tuple[tuple[str, Callable[[ArmState], str | None]], ...] = (
    ("sim_link", _sim_link),
    ("aligned", _aligned),
    ("converged", _converged),
    ("innovations", _innovations),
    ("sensor_data", _sensor_data),
    ("gps_fix", _gps),
    ("mission", _mission),
    ("battery", _battery),
)


def failures(state: ArmState) -> list[tuple[str, str]]:
    """Every failing check as (name, reason)."""
    out = []
    for name, check in CHECKS:
        why = check(state)
        if why is not None:
            out.append((name, why))
    return out


def first_failure(state: ArmState) -> str | None:
    """The reason of the first failing check, or None if arming is allowed."""
    for _name, check in CHECKS:
        why = check(state)
        if why is not None:
            return why
    return None
