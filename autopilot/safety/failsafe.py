"""Failsafes as a table: a condition, how long it must hold, and the action it takes.

:class:`FailsafeMachine` is fed an :class:`Inputs` every control step (sim
time, so every timeout scales with the lockstep speed-up) while the vehicle
is armed in flight, with the current :class:`~mavcontract.presets.Preset`
(its ``safety`` group and the estimator's ratio limit), and answers with the
failsafes that triggered or cleared on that step. It does no I/O and changes
no mode itself: the caller turns an action into a mode request, announces it
and logs it.

Rules latch while their condition holds; a rule with a ``recovered`` text
reports its recovery (a GCS link regained, offboard setpoints streaming
again: OFFBOARD may then be asked for anew), the battery rules stay latched
until disarm. Actions are ranked WARN < HOLD < RTL < LAND; a failsafe never
takes the vehicle to a less severe mode than the one it is in.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from mavcontract.presets import FailsafeAction as Action
from mavcontract.presets import Preset

__all__ = ["RULES", "Action", "Change", "FailsafeMachine", "Inputs", "Rule"]


@dataclass(frozen=True)
class Inputs:
    """What the failsafes read at one step (times in sim seconds)."""

    t: float
    gcs_silent_s: float | None  # since the last GCS HEARTBEAT; None: no GCS seen yet
    sensors_silent_s: float  # since the last HIL_SENSOR
    worst_ratio: float  # largest innovation test ratio of the aiding sensors
    distance_m: float  # horizontal, from home
    altitude_m: float  # above home
    battery: float | None  # charge fraction; None if unknown
    #: how far [m] outside the uploaded fence areas (> 0 a breach; -inf: no area)
    fence_out_m: float = -math.inf
    gps_silent_s: float = 0.0  # since the last GPS fix (autopilot.safety.sensor_data)
    in_offboard: bool = False  # flying OFFBOARD
    offboard_age_s: float = math.inf  # since the latest offboard setpoint


@dataclass(frozen=True)
class Rule:
    """One failsafe: ``when`` holds for ``delay`` s -> ``action``; ``text`` says why."""

    name: str
    when: Callable[[Inputs, Preset], bool]
    delay: Callable[[Preset], float]
    action: Callable[[Preset], Action]
    text: Callable[[Inputs, Preset], str]
    recovered: str  # said when the condition goes away; "" = latched until disarm
    #: when an active failsafe counts as gone (default: ``when`` no longer holds)
    clear: Callable[[Inputs, Preset], bool] | None = None


def _battery_below(level: Callable[[Preset], float]) -> Callable[[Inputs, Preset], bool]:
    return lambda i, p: i.battery is not None and math.isfinite(i.battery) and i.battery < level(p)


def _fence(i: Inputs, p: Preset) -> bool:
    s = p.safety
    return (
        (s.fence_hor_m > 0 and i.distance_m > s.fence_hor_m)
        or (s.fence_ver_m > 0 and i.altitude_m > s.fence_ver_m)
        or i.fence_out_m > 0.0
    )


#: how far back inside the fence [m] a breach must be before it clears (ours): a
#: vehicle holding where it crossed would otherwise flap between breach and clear
FENCE_MARGIN_M = 1.0


def _fence_cleared(i: Inputs, p: Preset) -> bool:
    s, m = p.safety, FENCE_MARGIN_M
    return not (
        (s.fence_hor_m > 0 and i.distance_m > s.fence_hor_m - m)
        or (s.fence_ver_m > 0 and i.altitude_m > s.fence_ver_m - m)
        or i.fence_out_m > -m
    )


def _fence_text(i: Inputs, p: Preset) -> str:
    if i.fence_out_m > 0.0:
        return f"geofence ({i.fence_out_m:.0f} m out of the area)"
    return f"geofence ({i.distance_m:.0f} m, up {i.altitude_m:.0f} m)"


def _pct(i: Inputs) -> str:
    return f"{100 * (i.battery or 0.0):.0f} %"


def _none(_p: Preset) -> float:
    return 0.0


RULES: tuple[Rule, ...] = (
    Rule("gcs_link",
         lambda i, p: i.gcs_silent_s is not None and i.gcs_silent_s > p.safety.dl_loss_s,
         _none, lambda p: p.safety.dl_action,
         lambda i, p: f"GCS link lost ({i.gcs_silent_s or 0.0:.2f} s)", "GCS link regained"),
    Rule("sensors",
         lambda i, p: i.sensors_silent_s > p.safety.sensor_loss_s,
         _none, lambda p: p.safety.sensor_action,
         lambda i, p: f"sensor link lost ({i.sensors_silent_s:.2f} s)", "sensor link regained"),
    Rule("estimator",
         lambda i, p: not math.isfinite(i.worst_ratio)
         or i.worst_ratio > p.estimator.unhealthy_ratio,
         lambda p: p.safety.ekf_fail_s, lambda p: p.safety.ekf_action,
         lambda i, p: f"estimator failure (ratio {i.worst_ratio:.1f})", "estimator recovered"),
    Rule("geofence", _fence, _none, lambda p: p.safety.fence_action,
         _fence_text, "in geofence", _fence_cleared),
    Rule("gps", lambda i, p: i.gps_silent_s > p.safety.data_loss_s, _none,
         lambda p: Action.LAND, lambda i, p: f"GPS lost ({i.gps_silent_s:.1f} s)", "GPS regained"),
    Rule("offboard",
         lambda i, p: i.in_offboard and i.offboard_age_s > p.safety.offboard_loss_s,
         _none, lambda p: p.safety.offboard_failsafe,
         lambda i, p: f"offboard lost ({i.offboard_age_s:.2f} s)", "offboard setpoints regained",
         lambda i, p: i.offboard_age_s <= p.safety.offboard_loss_s),
    Rule("battery_low", _battery_below(lambda p: p.safety.bat_low), _none,
         lambda p: Action.WARN, lambda i, p: f"battery low {_pct(i)}", ""),
    Rule("battery_critical", _battery_below(lambda p: p.safety.bat_crit), _none,
         lambda p: p.safety.bat_crit_action, lambda i, p: f"battery critical {_pct(i)}", ""),
    Rule("battery_emergency", _battery_below(lambda p: p.safety.bat_emergency), _none,
         lambda p: Action.LAND, lambda i, p: f"battery emergency {_pct(i)}", ""),
)  # fmt: skip


@dataclass(frozen=True)
class Change:
    """A failsafe that triggered (``triggered``) or cleared on this step."""

    rule: str
    triggered: bool
    action: Action
    text: str


class FailsafeMachine:
    """The state of every rule of :data:`RULES`: since when its condition holds, active or not."""

    def __init__(self, rules: tuple[Rule, ...] = RULES) -> None:
        self.rules = rules
        self._since: dict[str, float] = {}
        self.active: dict[str, Action] = {}

    def reset(self) -> None:
        """Forget everything (on disarm)."""
        self._since.clear()
        self.active.clear()

    @property
    def strongest(self) -> Action | None:
        """The most severe action of the active failsafes, or None."""
        return max(self.active.values(), default=None)

    def update(self, inp: Inputs, p: Preset) -> list[Change]:
        """Evaluate every rule at ``inp.t`` under the settings of ``p``; the failsafes
        that triggered or cleared."""
        out = []
        for r in self.rules:
            holds = r.when(inp, p)
            if r.name in self.active:
                gone = r.clear(inp, p) if r.clear is not None else not holds
                if gone and r.recovered:
                    self._since.pop(r.name, None)
                    out.append(Change(r.name, False, self.active.pop(r.name), r.recovered))
                continue
            if not holds:
                self._since.pop(r.name, None)
                continue
            since = self._since.setdefault(r.name, inp.t)
            if r.name not in self.active and inp.t - since >= r.delay(p) - 1e-9:
                act = Action(r.action(p))
                self.active[r.name] = act
                out.append(Change(r.name, True, act, r.text(inp, p)))
        return out
