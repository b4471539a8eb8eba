"""The dual-threshold supervisor (paper Sec. 2.4 and 3.1, Eq. 35-41).

Proactive layer, from the sampled reference position x_d(t_k) alone
(backward differences, Ts = the step)::

    v_k = (x_k - x_{k-1}) / Ts,  a_k = (v_k - v_{k-1}) / Ts,  j_k = (a_k - a_{k-1}) / Ts
    kappa_bar = kappa v_cmd^2 / g = |v x a| / (max(|v|, v_min) g)      (Eq. 35-36)
    j_bar     = mean over the last N_w samples of (|j| / j_lim)^2       (Eq. 37)
    P         = 0.7 kappa_bar + 0.3 j_bar                               (Eq. 38)

kappa v^2 simplifies to the centripetal acceleration |v x a| / |v|, which is
bounded by |a|; the v_min floor only avoids 0/0 at hover. P is 0 until three
differences exist (the first samples of a flight), so start-up makes no spike.

Confirmation layer, from the (estimated) attitude and body rates::

    Psi = beta max(|phi|, |theta|) + (1 - beta) |Omega|,  beta = exp(-lambda t)   (Eq. 39)

with t the time since the supervisor was started (flight start); it does not
restart at a switch. Tiers: low < 0.4 <= medium < 0.6 <= high (Table 4).

Switching is a pure function over a declarative table (:data:`TABLES`):
``next_law(table, current, conditions)``. Variants: ``dual`` (Eq. 40-41),
``proactive`` and ``attitude`` (single-threshold, Sec. 4.3), and the fixed
laws ``euler`` and ``geometric`` (no transitions; indices still computed).

Events: ``warning`` when, flying Euler, P rises above P_th or Psi rises into
the medium tier (the pre-switch warning of Table 4; the geometric law is
prepared, i.e. reset); ``switch`` to geometric and ``switch_back`` to Euler.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from autopilot.params import SupervisorParams

__all__ = [
    "TABLES",
    "Condition",
    "Event",
    "Law",
    "ProactiveIndex",
    "Supervisor",
    "SupervisorOutput",
    "Tier",
    "Transition",
    "Variant",
    "confirmation_index",
    "next_law",
]


class Law(enum.Enum):
    """The control law in charge."""

    EULER = "euler"
    GEOMETRIC = "geometric"


class Variant(enum.Enum):
    """Switching rule; the fixed laws are variants with no transitions."""

    DUAL = "switched"
    PROACTIVE = "proactive"
    ATTITUDE = "attitude"
    EULER = "euler"
    GEOMETRIC = "geometric"


class Tier(enum.IntEnum):
    """Attitude risk tiers of Table 4."""

    LOW = 0
    MEDIUM = 1
    HIGH = 2


class Condition(enum.Flag):
    """Facts about one step that transitions test."""

    NONE = 0
    P_HIGH = enum.auto()  # P > P_th
    P_LOW = enum.auto()  # P < hysteresis * P_th
    PSI_HIGH = enum.auto()  # Psi >= psi_high
    PSI_LOW = enum.auto()  # Psi < psi_medium


@dataclass(frozen=True)
class Transition:
    """Go to ``target`` when every flag of ``triggers`` holds."""

    target: Law
    triggers: Condition
    reason: str


TABLES: Mapping[Variant, Mapping[Law, tuple[Transition, ...]]] = {
    Variant.DUAL: {
        Law.EULER: (
            Transition(
                Law.GEOMETRIC, Condition.P_HIGH | Condition.PSI_HIGH, "P > P_th and Psi high"
            ),
        ),
        Law.GEOMETRIC: (
            Transition(Law.EULER, Condition.P_LOW | Condition.PSI_LOW, "P < 0.8 P_th and Psi low"),
        ),
    },
    Variant.PROACTIVE: {
        Law.EULER: (Transition(Law.GEOMETRIC, Condition.P_HIGH, "P > P_th"),),
        Law.GEOMETRIC: (Transition(Law.EULER, Condition.P_LOW, "P < 0.8 P_th"),),
    },
    Variant.ATTITUDE: {
        Law.EULER: (Transition(Law.GEOMETRIC, Condition.PSI_HIGH, "Psi high"),),
        Law.GEOMETRIC: (Transition(Law.EULER, Condition.PSI_LOW, "Psi low"),),
    },
    Variant.EULER: {Law.EULER: (), Law.GEOMETRIC: ()},
    Variant.GEOMETRIC: {Law.EULER: (), Law.GEOMETRIC: ()},
}

INITIAL_LAW: Mapping[Variant, Law] = {
    Variant.DUAL: Law.EULER,
    Variant.PROACTIVE: Law.EULER,
    Variant.ATTITUDE: Law.EULER,
    Variant.EULER: Law.EULER,
    Variant.GEOMETRIC: Law.GEOMETRIC,
}


def next_law(
    table: Mapping[Law, tuple[Transition, ...]], current: Law, conditions: Condition
) -> tuple[Law, Transition | None]:
    """The law after one step, and the transition taken (``None``: stay)."""
    for tr in table[current]:
        if tr.triggers in conditions:
            return tr.target, tr
    return current, None


def conditions_of(p: float, psi: float, prm: SupervisorParams) -> Condition:
    """The :class:`Condition` flags of indices ``p`` and ``psi``."""
    c = Condition.NONE
    if p > prm.p_th:
        c |= Condition.P_HIGH
    if p < prm.hysteresis * prm.p_th:
        c |= Condition.P_LOW
    if psi >= prm.psi_high:
        c |= Condition.PSI_HIGH
    if psi < prm.psi_medium:
        c |= Condition.PSI_LOW
    return c


def tier_of(psi: float, prm: SupervisorParams) -> Tier:
    if psi >= prm.psi_high:
        return Tier.HIGH
    if psi >= prm.psi_medium:
        return Tier.MEDIUM
    return Tier.LOW


def confirmation_index(
    t: float, roll: float, pitch: float, rates: np.ndarray, decay_lambda: float
) -> float:
    """Psi (Eq. 39) at ``t`` [s] since start, from roll/pitch [rad] and body rates [rad/s]."""
    beta = math.exp(-decay_lambda * t)
    rate = math.sqrt(float(rates[0]) ** 2 + float(rates[1]) ** 2 + float(rates[2]) ** 2)
    return beta * max(abs(roll), abs(pitch)) + (1.0 - beta) * rate


class ProactiveIndex:
    """P from successive reference positions (Eq. 35-38), one sample per step."""

    def __init__(self, prm: SupervisorParams, ts_s: float, gravity_m_s2: float) -> None:
        self._prm = prm
        self._ts = ts_s
        self._g = gravity_m_s2
        self.reset()

    def reset(self) -> None:
        self._x: tuple[float, float, float] | None = None
        self._v: tuple[float, float, float] | None = None
        self._a: tuple[float, float, float] | None = None
        self._window = [0.0] * self._prm.window_n
        self._next = 0
        self.kappa_bar = 0.0
        self.j_bar = 0.0
        self.value = 0.0

    def update(self, x: np.ndarray) -> float:
        """Take the reference position (3,) [m] of this step; return P."""
        ts = self._ts
        xk = (float(x[0]), float(x[1]), float(x[2]))
        xp, vp, ap = self._x, self._v, self._a
        self._x = xk
        if xp is None:
            return self.value
        v = ((xk[0] - xp[0]) / ts, (xk[1] - xp[1]) / ts, (xk[2] - xp[2]) / ts)
        self._v = v
        if vp is None:
            return self.value
        a = ((v[0] - vp[0]) / ts, (v[1] - vp[1]) / ts, (v[2] - vp[2]) / ts)
        self._a = a
        if ap is None:
            return self.value
        j2 = ((a[0] - ap[0]) ** 2 + (a[1] - ap[1]) ** 2 + (a[2] - ap[2]) ** 2) / ts**2
        prm = self._prm
        cx = v[1] * a[2] - v[2] * a[1]
        cy = v[2] * a[0] - v[0] * a[2]
        cz = v[0] * a[1] - v[1] * a[0]
        speed = max(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2), prm.min_speed_m_s)
        self.kappa_bar = math.sqrt(cx * cx + cy * cy + cz * cz) / (speed * self._g)
        self._window[self._next] = j2 / prm.jerk_limit_m_s3**2
        self._next = (self._next + 1) % prm.window_n
        self.j_bar = sum(self._window) / prm.window_n
        self.value = prm.weight_curvature * self.kappa_bar + prm.weight_jerk * self.j_bar
        return self.value


@dataclass(frozen=True)
class Event:
    """A warning, switch or switch-back, with the indices that caused it."""

    t: float
    kind: str  # "warning" | "switch" | "switch_back"
    p: float
    psi: float
    tier: Tier
    law: Law  # the law in charge after the event
    reason: str

    def as_dict(self) -> dict[str, object]:
        return {
            "t": round(self.t, 6),
            "kind": self.kind,
            "P": self.p,
            "Psi": self.psi,
            "tier": self.tier.name.lower(),
            "law": self.law.value,
            "reason": self.reason,
        }


@dataclass(frozen=True)
class SupervisorOutput:
    """What the supervisor decided this step."""

    law: Law
    p: float
    psi: float
    tier: Tier
    events: tuple[Event, ...]


class Supervisor:
    """Runs both indices each step and picks the law by the variant's table.

    Parameters
    ----------
    prm : SupervisorParams
    variant : Variant
    ts_s : float
        Step [s] of the backward differences.
    gravity_m_s2 : float
    """

    def __init__(
        self, prm: SupervisorParams, variant: Variant, ts_s: float, gravity_m_s2: float
    ) -> None:
        self.prm = prm
        self.variant = variant
        self._table = TABLES[variant]
        self.proactive = ProactiveIndex(prm, ts_s, gravity_m_s2)
        self.events: list[Event] = []
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        """Start over at time ``t0`` [s] (flight start): Euler law, empty history."""
        self.proactive.reset()
        self._t0 = t0
        self.law = INITIAL_LAW[self.variant]
        self._p_high = False
        self._tier = Tier.LOW
        self.events = []

    def step(
        self, t: float, ref_x: np.ndarray, roll: float, pitch: float, rates: np.ndarray
    ) -> SupervisorOutput:
        """One step at time ``t`` [s]: reference position NED [m], attitude [rad], rates [rad/s]."""
        prm = self.prm
        p = self.proactive.update(ref_x)
        psi = confirmation_index(t - self._t0, roll, pitch, rates, prm.decay_lambda)
        tier = tier_of(psi, prm)
        new: list[Event] = []
        switching = self._table[Law.EULER] != ()
        if switching and self.law is Law.EULER:
            p_high = p > prm.p_th
            if p_high and not self._p_high:
                new.append(Event(t, "warning", p, psi, tier, self.law, "P above P_th"))
            if tier >= Tier.MEDIUM > self._tier:
                new.append(Event(t, "warning", p, psi, tier, self.law, "Psi medium"))
        self._p_high = p > prm.p_th
        self._tier = tier
        law, tr = next_law(self._table, self.law, conditions_of(p, psi, prm))
        if tr is not None:
            kind = "switch" if law is Law.GEOMETRIC else "switch_back"
            new.append(Event(t, kind, p, psi, tier, law, tr.reason))
            self.law = law
        self.events.extend(new)
        return SupervisorOutput(self.law, p, psi, tier, tuple(new))
