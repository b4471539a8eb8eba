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
prepared, i.e. reset), debounced: the same cause warns again only after it has
been absent for ``warning_rearm_s``; ``switch`` to geometric and
``switch_back`` to Euler.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping
from dataclasses import dataclass
from time import perf_counter_ns
from typing import NamedTuple

import numpy as np
from numba import njit

from autopilot.control.rotation import quat_to_euler
from autopilot.control.types import Reference, State
from autopilot.cputime import charge, charge_since, new_meter, now_ns
from mavcontract.presets import SupervisorParams
from mavcontract.streams import Law, Tier, Variant

__all__ = [
    "PSI_WARNING",
    "P_WARNING",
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
    "decide_core",
    "law_table",
    "next_law",
]


#: a NamedTuple built without its Python-level ``__new__`` (the same tuple, cheaper)
_new = tuple.__new__
_EULER, _GEOMETRIC = Law.EULER, Law.GEOMETRIC
_LOW, _MEDIUM, _HIGH = Tier.LOW, Tier.MEDIUM, Tier.HIGH

#: the reasons of the two pre-switch warnings (Event.reason)
P_WARNING = "P above P_th"
PSI_WARNING = "Psi medium"


class Condition(enum.Flag):
    """Facts about one step that transitions test."""

    NONE = 0
    P_HIGH = enum.auto()  # P > P_th
    P_LOW = enum.auto()  # P < hysteresis * P_th
    PSI_HIGH = enum.auto()  # Psi >= psi_high
    PSI_LOW = enum.auto()  # Psi < psi_medium


# The bit order Supervisor.step builds its masks in.
_BITS = (Condition.P_HIGH, Condition.P_LOW, Condition.PSI_HIGH, Condition.PSI_LOW)
assert [b.value for b in _BITS] == [1, 2, 4, 8]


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


def _compile(
    table: Mapping[Law, tuple[Transition, ...]],
) -> dict[tuple[Law, int], tuple[Law, Transition | None]]:
    """``next_law`` for every law and every condition bit mask, as a lookup."""
    n = 1 << len(_BITS)
    return {(law, m): next_law(table, law, Condition(m)) for law in Law for m in range(n)}


#: :func:`decide_core`'s tier numbers (0 LOW, 1 MEDIUM, 2 HIGH) and law numbers (0, 1)
TIERS = (_LOW, _MEDIUM, _HIGH)
LAWS = (_EULER, _GEOMETRIC)
#: :func:`decide_core`'s answer: bits 0-1 the tier, then these flags, bits 8-11 the mask
D_CHANGED, D_P_HIGH, D_PSI_UP, D_TRANSITION, D_GEOMETRIC = 4, 8, 16, 32, 64


def law_table(compiled: Mapping[tuple[Law, int], tuple[Law, Transition | None]]) -> np.ndarray:
    """(2, 16) int64 of a compiled table (:func:`_compile`) for :func:`decide_core`: the
    law number a transition leads to from law row, condition mask column; -1: stay."""
    out = np.full((2, 1 << len(_BITS)), -1, dtype=np.int64)
    for row, law in enumerate(LAWS):
        for mask in range(out.shape[1]):
            target, tr = compiled[law, mask]
            if tr is not None:
                out[row, mask] = LAWS.index(target)
    return out


@njit(cache=True)
def tier_number(psi: float, psi_high: float, psi_med: float) -> int:  # pragma: no cover
    """The Table 4 tier of ``psi`` as a :data:`TIERS` number (0 LOW, 1 MEDIUM, 2 HIGH)."""
    return 2 if psi >= psi_high else 1 if psi >= psi_med else 0


@njit(cache=True)
def condition_mask(
    p: float, psi: float, p_th: float, p_back: float, psi_high: float, psi_med: float
) -> int:  # pragma: no cover - compiled
    """The condition bits (order of ``_BITS``) of indices ``p`` and ``psi``."""
    return ((1 if p > p_th else 0) | (1 if p < p_back else 0) << 1
            | (1 if psi >= psi_high else 0) << 2 | (1 if psi < psi_med else 0) << 3)  # fmt: skip


@njit(cache=True)
def decide_core(
    c: np.ndarray, p: float, psi: float, law: int, p_was: bool, psi_was: bool, table: np.ndarray
) -> int:  # pragma: no cover - compiled
    """The decisions of :meth:`Supervisor.decide` (and of the compiled flight stretch,
    ``sim.stretch``) from this step's ``p`` and ``psi``, the thresholds ``c`` = [P_th,
    hysteresis P_th, psi_high, psi_medium], the law in charge (0 Euler, 1 geometric),
    last step's warning causes and the :func:`law_table`. One int: bits 0-1 the tier
    (:data:`TIERS`), D_CHANGED a cause came or went, D_P_HIGH and D_PSI_UP the causes
    now, D_TRANSITION a transition taken (D_GEOMETRIC: to the geometric law), bits 8-11
    the condition mask (order of ``_BITS``)."""
    tier = tier_number(psi, c[2], c[3])
    p_high = p > c[0]
    psi_up = tier != 0
    mask = condition_mask(p, psi, c[0], c[1], c[2], c[3])
    out = tier | mask << 8
    if p_high != p_was or psi_up != psi_was:
        out |= D_CHANGED
    if p_high:
        out |= D_P_HIGH
    if psi_up:
        out |= D_PSI_UP
    target = table[law, mask]
    if target >= 0:
        out |= D_TRANSITION
        if target == 1:
            out |= D_GEOMETRIC
    return out


def conditions_of(p: float, psi: float, prm: SupervisorParams) -> Condition:
    """The :class:`Condition` flags of indices ``p`` and ``psi`` (:func:`decide_core`'s)."""
    return Condition(
        condition_mask(p, psi, prm.p_th, prm.hysteresis * prm.p_th, prm.psi_high,
                       prm.psi_medium)
    )  # fmt: skip


def tier_of(psi: float, prm: SupervisorParams) -> Tier:
    """The Table 4 tier of ``psi`` (:func:`decide_core`'s)."""
    return TIERS[tier_number(psi, prm.psi_high, prm.psi_medium)]


@njit(cache=True)
def confirmation_index(
    t: float, roll: float, pitch: float, rates: np.ndarray, decay_lambda: float
) -> float:  # pragma: no cover - compiled
    """Psi (Eq. 39) at ``t`` [s] since start, from roll/pitch [rad] and body rates [rad/s]."""
    beta = math.exp(-decay_lambda * t)
    rate = math.sqrt(rates[0] ** 2 + rates[1] ** 2 + rates[2] ** 2)
    return beta * max(abs(roll), abs(pitch)) + (1.0 - beta) * rate


@njit(cache=True)
def _proactive_update(
    h: np.ndarray, window: np.ndarray, x: np.ndarray, c: np.ndarray
) -> float:  # pragma: no cover - compiled
    """Advance the proactive layer by one reference position ``x`` (3,).

    ``h`` holds [x_prev(3), v_prev(3), a_prev(3), samples seen, window slot,
    kappa_bar, j_bar, P]; ``c`` = [Ts, g, j_lim, w_kappa, w_jerk, v_min].
    """
    ts = c[0]
    seen = int(h[9])
    h[9] = min(seen + 1, 3)
    v = (x - h[0:3]) / ts
    a = (v - h[3:6]) / ts
    ok = seen >= 3
    if ok:
        j = (a - h[6:9]) / ts
        speed = max(math.sqrt(v[0] ** 2 + v[1] ** 2 + v[2] ** 2), c[5])
        cx = v[1] * a[2] - v[2] * a[1]
        cy = v[2] * a[0] - v[0] * a[2]
        cz = v[0] * a[1] - v[1] * a[0]
        h[11] = math.sqrt(cx * cx + cy * cy + cz * cz) / (speed * c[1])
        slot = int(h[10])
        window[slot] = (j[0] ** 2 + j[1] ** 2 + j[2] ** 2) / c[2] ** 2
        h[10] = (slot + 1) % window.size
        h[12] = window.sum() / window.size
        h[13] = c[3] * h[11] + c[4] * h[12]
    h[0:3] = x
    if seen >= 1:
        h[3:6] = v
    if seen >= 2:
        h[6:9] = a
    return h[13]


@njit(cache=True)
def _both_indices(
    h: np.ndarray,
    window: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    r: np.ndarray,
    t_rel: float,
    decay_lambda: float,
) -> float:  # pragma: no cover - compiled
    """P (left in ``h``, see :func:`_proactive_update`) and Psi (returned) of one step
    from a State vector ``s`` and a Reference vector ``r``; NaN, with the history
    untouched, if either holds a NaN or inf."""
    for i in range(s.size):  # loops: no temporary arrays
        if not math.isfinite(s[i]):
            return np.nan
    for i in range(r.size):
        if not math.isfinite(r[i]):
            return np.nan
    _proactive_update(h, window, r[0:3], c)
    roll, pitch, _ = quat_to_euler(s[6:10])
    return confirmation_index(t_rel, roll, pitch, s[10:13], decay_lambda)


@njit(cache=True)
def indices_timed(
    meter: np.ndarray, h: np.ndarray, window: np.ndarray, c: np.ndarray, s: np.ndarray,
    r: np.ndarray, t_rel: float, decay_lambda: float,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """:func:`_both_indices`, its duration added to ``meter`` (``autopilot.cputime``)."""
    t0 = now_ns(meter)
    psi = _both_indices(h, window, c, s, r, t_rel, decay_lambda)
    charge(meter, t0)
    return psi


@njit(cache=True)
def decide_timed(
    meter: np.ndarray, c: np.ndarray, p: float, psi: float, law: int, p_was: bool,
    psi_was: bool, table: np.ndarray,
) -> int:  # pragma: no cover - compiled  # fmt: skip
    """:func:`decide_core`, its duration added to ``meter`` (``autopilot.cputime``)."""
    t0 = now_ns(meter)
    code = decide_core(c, p, psi, law, p_was, psi_was, table)
    charge(meter, t0)
    return code


class ProactiveIndex:
    """P from successive reference positions (Eq. 35-38), one sample per step."""

    def __init__(self, prm: SupervisorParams, ts_s: float, gravity_m_s2: float) -> None:
        self.ts_s, self.gravity_m_s2 = ts_s, gravity_m_s2
        self._c = np.array(
            [
                ts_s,
                gravity_m_s2,
                prm.jerk_limit_m_s3,
                prm.weight_curvature,
                prm.weight_jerk,
                prm.min_speed_m_s,
            ]
        )
        self._window = np.zeros(prm.window_n)
        self._h = np.zeros(14)
        self.reset()

    def reset(self) -> None:
        self._h[:] = 0.0
        self._window[:] = 0.0

    @property
    def window_size(self) -> int:
        return int(self._window.size)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The compiled update's (:func:`_both_indices`) history ``h``, reference window
        and figures: the arrays themselves, which it works in place (a compiled caller
        such as ``sim.stretch`` hands them to it as :meth:`Supervisor.indices` does)."""
        return self._h, self._window, self._c

    def restore(self, other: ProactiveIndex) -> None:
        """Take over the history of ``other`` (same window size)."""
        self._h[:] = other._h
        self._window[:] = other._window

    def update_with_psi(
        self, t_rel: float, state: State, ref: Reference, decay_lambda: float
    ) -> tuple[float, float]:
        """Advance P by ``ref`` and compute Psi of ``state`` at ``t_rel`` [s], in one call.

        Raises ``ValueError`` (history untouched) if the state or reference is not finite.
        """
        psi = _both_indices(self._h, self._window, self._c, state.vector, ref.vector,
                            t_rel, decay_lambda)  # fmt: skip
        if psi != psi:
            raise ValueError("non-finite state or reference given to the supervisor")
        return float(self._h[13]), float(psi)

    @property
    def kappa_bar(self) -> float:
        """Normalised curvature of the last step [-]."""
        return float(self._h[11])

    @property
    def j_bar(self) -> float:
        """Windowed normalised jerk of the last step [-]."""
        return float(self._h[12])

    @property
    def value(self) -> float:
        """P of the last step [-]."""
        return float(self._h[13])

    def update(self, x: np.ndarray) -> float:
        """Take the reference position (3,) NED [m] of this step; return P."""
        return float(_proactive_update(self._h, self._window, x, self._c))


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


class SupervisorOutput(NamedTuple):
    """What the supervisor decided this step (built every step: a NamedTuple)."""

    law: Law
    p: float
    psi: float
    tier: Tier
    events: tuple[Event, ...]


class SupervisorHandOver(NamedTuple):
    """:meth:`Supervisor.hand_over`."""

    h: np.ndarray
    window: np.ndarray
    proactive: np.ndarray
    decay_lambda: float
    t0: float
    thresholds: np.ndarray
    table: np.ndarray
    law: int
    p_was: bool
    psi_was: bool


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
        self._set_rule(prm, variant)
        self.proactive = ProactiveIndex(prm, ts_s, gravity_m_s2)
        self.events: list[Event] = []
        #: CPU of the compiled indices and decisions (``autopilot.cputime``)
        self.meter = new_meter()
        self.reset()

    def _set_rule(self, prm: SupervisorParams, variant: Variant) -> None:
        """The thresholds and the compiled table of ``variant`` (the hot path reads
        these: plain floats, and one 16-entry list per law so no enum is hashed)."""
        self.prm, self.variant = prm, variant
        self._table = TABLES[variant]
        self._compiled = _compile(self._table)
        self._c = (prm.p_th, prm.hysteresis * prm.p_th, prm.psi_high, prm.psi_medium)
        n = 1 << len(_BITS)
        self._next_euler = [self._compiled[Law.EULER, m] for m in range(n)]
        self._next_geometric = [self._compiled[Law.GEOMETRIC, m] for m in range(n)]
        self._c_array = np.array(self._c)  # decide_core's thresholds
        self._law_table = law_table(self._compiled)
        self._switching = self._table[Law.EULER] != ()
        self._lambda = prm.decay_lambda

    def retune(self, prm: SupervisorParams, variant: Variant) -> None:
        """New thresholds and rule from the next step on; the law in charge and the
        reference history are kept (the history restarts if N_w changed)."""
        window = self.proactive
        self._set_rule(prm, variant)
        self.proactive = ProactiveIndex(prm, window.ts_s, window.gravity_m_s2)
        if prm.window_n == window.window_size:
            self.proactive.restore(window)

    def reset(self, t0: float = 0.0) -> None:
        """Start over at time ``t0`` [s] (flight start): Euler law, empty history."""
        self.proactive.reset()
        self._t0 = t0
        self.law = INITIAL_LAW[self.variant]
        # per warning cause: present last step, and since when it has been absent
        self._present = {P_WARNING: False, PSI_WARNING: False}
        self._absent_since = {P_WARNING: -math.inf, PSI_WARNING: -math.inf}
        self._p_was = self._psi_was = False  # the two of _present, as plain flags
        self.events = []

    def hand_over(self) -> SupervisorHandOver:
        """What a compiled caller needs to run :meth:`indices` and :meth:`decide` itself
        (``sim.stretch``) on steps that decide nothing (no cause comes or goes, no
        transition: it stops before such a step, so nothing needs taking back): the
        proactive layer's arrays, the decay and start time, :func:`decide_core`'s
        thresholds and table (the arrays themselves: read only), the law's number and
        last step's causes."""
        return SupervisorHandOver(*self.proactive.arrays(), self._lambda, self._t0,
                                  self._c_array, self._law_table,
                                  0 if self.law is _EULER else 1, self._p_was,
                                  self._psi_was)  # fmt: skip

    def quiet_output(self, p: float, psi: float, tier: int) -> SupervisorOutput:
        """The output of a step that decided nothing, its tier a :data:`TIERS` number."""
        return _new(SupervisorOutput, (self.law, p, psi, TIERS[tier], ()))

    def indices(self, t: float, state: State, ref: Reference) -> tuple[float, float]:
        """P and Psi of this step (advances the proactive layer's history)."""
        pro = self.proactive  # pro.update_with_psi(t - self._t0, state, ref, ...), inlined
        psi = indices_timed(self.meter, pro._h, pro._window, pro._c, state.vector, ref.vector,
                            t - self._t0, self._lambda)  # fmt: skip
        if psi != psi:
            raise ValueError("non-finite state or reference given to the supervisor")
        return float(pro._h[13]), float(psi)

    def step(self, t: float, state: State, ref: Reference) -> SupervisorOutput:
        """One step at time ``t`` [s] on the state (truth or estimate) and the reference."""
        p, psi = self.indices(t, state, ref)
        return self.decide(t, p, psi)

    def step_given_p(self, t: float, state: State, ref: Reference, p: float) -> SupervisorOutput:
        """:meth:`step` with P [-] estimated elsewhere (OFFBOARD: from the setpoints'
        history); Psi from ``state``. ValueError if the state, the reference or P is
        not finite (nothing changes then)."""
        s = state.vector
        if not (np.isfinite(s).all() and np.isfinite(ref.vector).all() and math.isfinite(p)):
            raise ValueError("non-finite state, reference or P given to the supervisor")
        t0 = perf_counter_ns()
        roll, pitch, _ = quat_to_euler(s[6:10])
        psi = confirmation_index(t - self._t0, roll, pitch, s[10:13], self.prm.decay_lambda)
        charge_since(self.meter, t0)
        return self.decide(t, p, float(psi))

    def decide(self, t: float, p: float, psi: float) -> SupervisorOutput:
        """The switching half of :meth:`step`: warnings and the law, from this step's
        indices ``p`` and ``psi`` at time ``t`` [s]. The thresholds act only here, so
        re-deciding logged indices with other thresholds replays a flight (what-if)."""
        geo = 0 if self.law is _EULER else 1
        code = decide_timed(self.meter, self._c_array, p, psi, geo, self._p_was, self._psi_was,
                           self._law_table)  # fmt: skip
        tier = TIERS[code & 3]
        new: list[Event] = []
        if code & D_CHANGED:  # a cause came or went
            p_high, psi_up = code & D_P_HIGH != 0, code & D_PSI_UP != 0
            self._p_was, self._psi_was = p_high, psi_up
            self._warn(t, p, psi, tier, ((P_WARNING, p_high), (PSI_WARNING, psi_up)), new)
        if code & D_TRANSITION:
            law, tr = (self._next_geometric if geo else self._next_euler)[code >> 8]
            kind = "switch" if law is _GEOMETRIC else "switch_back"
            new.append(Event(t, kind, p, psi, tier, law, tr.reason))  # type: ignore[union-attr]
            self.law = law
        if not new:
            return _new(SupervisorOutput, (self.law, p, psi, tier, ()))  # every step: no __new__
        self.events.extend(new)
        return SupervisorOutput(self.law, p, psi, tier, tuple(new))

    def _warn(self, t: float, p: float, psi: float, tier: Tier,
              causes: tuple[tuple[str, bool], ...], new: list[Event]) -> None:  # fmt: skip
        """Warnings of the causes that appeared (debounced), absences of those that went."""
        for reason, present in causes:
            was = self._present[reason]
            self._present[reason] = present
            if present and not was:
                rearmed = t - self._absent_since[reason] >= self.prm.warning_rearm_s
                if rearmed and self._switching and self.law is Law.EULER:
                    new.append(Event(t, "warning", p, psi, tier, self.law, reason))
            elif was and not present:
                self._absent_since[reason] = t
