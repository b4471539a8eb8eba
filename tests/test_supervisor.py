"""The dual-threshold supervisor: table, indices, hysteresis, events."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from autopilot.control.rotation import euler_to_quat
from autopilot.control.types import Reference, State
from autopilot.supervisor import (
    INITIAL_LAW,
    TABLES,
    Condition,
    Law,
    ProactiveIndex,
    Supervisor,
    Tier,
    Variant,
    conditions_of,
    confirmation_index,
    next_law,
    tier_of,
)
from mavcontract.presets import Preset, SupervisorParams

PRM = SupervisorParams()
E, G = Law.EULER, Law.GEOMETRIC


def test_every_variant_has_an_entry_for_every_law() -> None:
    for variant in Variant:
        assert set(TABLES[variant]) == set(Law), variant
        assert variant in INITIAL_LAW


# One row per case: (message, variant, current, P, Psi, expected law).
# P_th = 0.65, back below 0.52; Psi tiers 0.4 / 0.6.
CASES = [
    ("dual: both high switches", Variant.DUAL, E, 0.70, 0.65, G),
    ("dual: P high alone stays", Variant.DUAL, E, 0.70, 0.50, E),
    ("dual: Psi high alone stays", Variant.DUAL, E, 0.60, 0.90, E),
    ("dual: Psi exactly 0.6 counts as high", Variant.DUAL, E, 0.70, 0.60, G),
    ("dual: P exactly P_th does not count", Variant.DUAL, E, 0.65, 0.90, E),
    ("dual: both low switches back", Variant.DUAL, G, 0.50, 0.30, E),
    ("dual: P in band keeps geometric", Variant.DUAL, G, 0.60, 0.30, G),
    ("dual: Psi medium keeps geometric", Variant.DUAL, G, 0.10, 0.50, G),
    ("dual: Psi exactly 0.4 is not low", Variant.DUAL, G, 0.10, 0.40, G),
    ("proactive: P high switches", Variant.PROACTIVE, E, 0.70, 0.00, G),
    ("proactive: Psi ignored", Variant.PROACTIVE, E, 0.10, 2.00, E),
    ("proactive: P low switches back", Variant.PROACTIVE, G, 0.50, 2.00, E),
    ("proactive: P in band stays", Variant.PROACTIVE, G, 0.55, 0.00, G),
    ("attitude: Psi high switches", Variant.ATTITUDE, E, 0.00, 0.70, G),
    ("attitude: P ignored", Variant.ATTITUDE, E, 5.00, 0.50, E),
    ("attitude: Psi low switches back", Variant.ATTITUDE, G, 5.00, 0.30, E),
    ("attitude: Psi medium stays", Variant.ATTITUDE, G, 0.00, 0.50, G),
    ("euler fixed never leaves", Variant.EULER, E, 5.00, 5.00, E),
    ("geometric fixed never leaves", Variant.GEOMETRIC, G, 0.00, 0.00, G),
]


@pytest.mark.parametrize(("msg", "variant", "current", "p", "psi", "expected"), CASES)
def test_transition_table(
    msg: str, variant: Variant, current: Law, p: float, psi: float, expected: Law
) -> None:
    law, _ = next_law(TABLES[variant], current, conditions_of(p, psi, PRM))
    assert law is expected, msg


def _spec(variant: Variant, current: Law, c: Condition) -> Law:
    """Eq. 40-41 and Sec. 4.3 written independently of the table."""
    up = {
        Variant.DUAL: Condition.P_HIGH in c and Condition.PSI_HIGH in c,
        Variant.PROACTIVE: Condition.P_HIGH in c,
        Variant.ATTITUDE: Condition.PSI_HIGH in c,
    }
    down = {
        Variant.DUAL: Condition.P_LOW in c and Condition.PSI_LOW in c,
        Variant.PROACTIVE: Condition.P_LOW in c,
        Variant.ATTITUDE: Condition.PSI_LOW in c,
    }
    if variant in (Variant.EULER, Variant.GEOMETRIC):
        return current
    if current is E:
        return G if up[variant] else E
    return E if down[variant] else G


def test_all_condition_combinations_match_the_equations() -> None:
    flags = [Condition.P_HIGH, Condition.P_LOW, Condition.PSI_HIGH, Condition.PSI_LOW]
    for variant, current in itertools.product(Variant, Law):
        for bits in itertools.product([False, True], repeat=4):
            c = Condition.NONE
            for on, f in zip(bits, flags, strict=True):
                if on:
                    c |= f
            law, _ = next_law(TABLES[variant], current, c)
            assert law is _spec(variant, current, c), (variant, current, c)


def test_tiers() -> None:
    assert tier_of(0.39, PRM) is Tier.LOW
    assert tier_of(0.40, PRM) is Tier.MEDIUM
    assert tier_of(0.59, PRM) is Tier.MEDIUM
    assert tier_of(0.60, PRM) is Tier.HIGH


def test_confirmation_index_blends_attitude_into_rate() -> None:
    rates = np.array([0.0, 0.0, 2.0])
    assert confirmation_index(0.0, 0.5, -0.7, rates, 0.1) == pytest.approx(0.7)
    beta = math.exp(-0.1 * 10.0)
    assert confirmation_index(10.0, 0.5, -0.7, rates, 0.1) == pytest.approx(
        beta * 0.7 + (1 - beta) * 2.0
    )


def _circle_positions(radius: float, speed: float, n: int, ts: float) -> np.ndarray:
    om = speed / radius
    t = np.arange(n) * ts
    return np.stack([radius * np.cos(om * t), radius * np.sin(om * t), np.zeros(n)], axis=1)


def test_curvature_index_of_a_circle_is_centripetal_over_g() -> None:
    # kappa_bar = kappa v^2 / g = (v^2 / R) / g for a circle at constant speed.
    idx = ProactiveIndex(PRM, 0.01, 9.8)
    for x in _circle_positions(5.0, 6.0, 300, 0.01):
        idx.update(x)
    assert idx.kappa_bar == pytest.approx(6.0**2 / 5.0 / 9.8, rel=1e-3)
    # jerk of a circle: v^3 / R^2 = 8.64 m/s^3
    assert idx.j_bar == pytest.approx((6.0**3 / 25.0 / 15.0) ** 2, rel=1e-2)
    assert idx.value == pytest.approx(0.7 * idx.kappa_bar + 0.3 * idx.j_bar)


def test_no_division_by_zero_at_hover() -> None:
    idx = ProactiveIndex(PRM, 0.01, 9.8)
    for _ in range(50):
        p = idx.update(np.array([1.0, 2.0, -5.0]))
    assert p == 0.0 and math.isfinite(idx.kappa_bar)


def test_no_start_up_spike() -> None:
    # Starting on a moving reference must not read the first samples as a jump.
    idx = ProactiveIndex(PRM, 0.01, 9.8)
    ps = [idx.update(x) for x in _circle_positions(100.0, 3.0, 10, 0.01)]
    assert max(ps) < 0.02


HOVER = State.of([0.0, 0.0, -5.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
STILL = Reference.of([0.0, 0.0, -5.0])


def _scripted(
    variant: Variant, ps: list[float], psis: list[float], prm: SupervisorParams = PRM
) -> Supervisor:
    """Drive a supervisor's decision logic with scripted P and Psi values."""
    sup = Supervisor(prm, variant, 0.01, 9.8)
    values = iter(zip(ps, psis, strict=True))
    sup.indices = lambda t, state, ref: next(values)  # type: ignore[method-assign]
    for k in range(len(ps)):
        sup.step(k * 0.01, HOVER, STILL)
    return sup


def test_event_order_and_times_on_a_scripted_sequence() -> None:
    #        k: 0    1    2    3    4    5    6    7    8    9
    ps = [0.1, 0.7, 0.7, 0.7, 0.7, 0.6, 0.5, 0.5, 0.5, 0.5]
    psis = [0.1, 0.1, 0.45, 0.62, 0.5, 0.3, 0.3, 0.3, 0.5, 0.3]
    sup = _scripted(Variant.DUAL, ps, psis, dataclasses.replace(PRM, warning_rearm_s=0.0))
    got = [(round(e.t, 2), e.kind, e.reason) for e in sup.events]
    assert got == [
        (0.01, "warning", "P above P_th"),
        (0.02, "warning", "Psi medium"),
        (0.03, "switch", "P > P_th and Psi high"),
        (0.06, "switch_back", "P < 0.8 P_th and Psi low"),
        (0.08, "warning", "Psi medium"),  # back on Euler, a new warning
    ]
    assert sup.events[2].law is G and sup.events[3].law is E


def test_warnings_are_debounced() -> None:
    # Psi flickering across 0.4 every step for 3 s warns once; after 1.5 s
    # without the cause (re-arm time 1 s) it warns again.
    flicker = [0.45, 0.35] * 150
    psis = flicker + [0.1] * 150 + [0.45]
    sup = _scripted(Variant.DUAL, [0.0] * len(psis), psis)
    warns = [e for e in sup.events if e.kind == "warning"]
    assert [round(e.t, 2) for e in warns] == [0.0, 4.5]


def test_hysteresis_prevents_chatter() -> None:
    # Given noise around both switch thresholds after a switch, the dual rule
    # switches once, not at every crossing; without hysteresis it would chatter.
    rng = np.random.default_rng(1)
    n = 400
    ps = list(0.65 + rng.normal(0, 0.05, n))
    psis = list(np.clip(0.6 + rng.normal(0, 0.1, n), 0, None))
    ps[0], psis[0] = 0.9, 0.9  # start with a clear switch
    sup = _scripted(Variant.DUAL, ps, psis)
    changes = [e for e in sup.events if e.kind in ("switch", "switch_back")]
    assert len(changes) == 1
    flat = dataclasses.replace(PRM, hysteresis=1.0, psi_medium=PRM.psi_high)
    sup2 = _scripted(Variant.DUAL, ps, psis, flat)
    assert sum(e.kind in ("switch", "switch_back") for e in sup2.events) > 10


def test_indices_from_state_and_reference() -> None:
    # Psi reads the state's attitude and rates; P the reference history.
    sup = Supervisor(PRM, Variant.DUAL, 0.01, 9.8)
    tilted = State.of([0, 0, -5.0], [0, 0, 0], euler_to_quat(0.3, -0.5, 1.0), [0.0, 0.0, 0.2])
    p, psi = sup.indices(0.0, tilted, STILL)
    assert p == 0.0 and psi == pytest.approx(0.5)


def test_fixed_laws_emit_no_events(paper: Preset) -> None:
    for variant in (Variant.EULER, Variant.GEOMETRIC):
        sup = _scripted(variant, [0.9] * 5, [0.9] * 5)
        assert sup.events == []
