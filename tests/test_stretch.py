"""The compiled IMU stretch (``sim.stretch``) flies what the Python path flies, bit for
bit, and counts the same work on the CPU meters (``autopilot.cputime``).

A flight with the stretch on and the same flight with it off must log the same true
and estimated states, references, rotor thrusts, laws, indices and events, to the
last bit, and end the same way; the meters must count the same calls, so each step's
work is counted once whichever path ran it (a stretch that stops rewinds them).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import autopilot.estimation.ekf as ekf_module
import autopilot.supervisor as supervisor_module
import sim.run as run_module
from autopilot.control.custom import LawChoice
from autopilot.cputime import M_CALLS, M_NS, charge, new_meter, now_ns, rewind
from autopilot.supervisor import Variant
from mavcontract.presets import NOISE_PRESETS, get_preset
from sim import stretch
from sim.run import FlightResult, fly

_HISTORIES = ("t", "state", "x_ref", "rotor_n", "law", "p", "psi", "estimate", "nees")
_TIMING = {"cpu_ms", "cpu_us_per_step", "est_cpu_ms", "wall_s", "realtime_factor"}


def _difference(a: FlightResult, b: FlightResult) -> str | None:
    """The first thing two flights do not share (timing aside), or None."""
    for name in _HISTORIES:
        x, y = getattr(a.log, name), getattr(b.log, name)
        if (x is None) != (y is None):
            return name
        if x is not None and (x.shape != y.shape or x.tobytes() != y.tobytes()):
            return name
    sa, sb = a.summary(), b.summary()
    for key, va in sa.items():
        vb = sb[key]
        if key in _TIMING or (isinstance(va, float) and math.isnan(va) and math.isnan(vb)):
            continue
        if va != vb:
            return key
    return None if a.events == b.events else "events"


@contextmanager
def _stretch(on: bool) -> Iterator[tuple[list[np.ndarray], dict[str, int]]]:
    """The stretch on or off, the meters made meanwhile and its stop reasons counted."""
    made: list[np.ndarray] = []

    def recording() -> np.ndarray:
        made.append(new_meter())
        return made[-1]

    saved = stretch.ENABLED, stretch.STOPS, supervisor_module.new_meter, ekf_module.new_meter
    stops: dict[str, int] = {}
    stretch.ENABLED, stretch.STOPS = on, stops
    supervisor_module.new_meter = ekf_module.new_meter = recording
    try:
        yield made, stops
    finally:
        (stretch.ENABLED, stretch.STOPS, supervisor_module.new_meter,
         ekf_module.new_meter) = saved  # fmt: skip


@contextmanager
def _sensor_rates(gps_hz: float, baro_hz: float, mag_hz: float) -> Iterator[str]:
    """A noise preset named for the duration, MEMS noise at these aiding rates [Hz]."""
    name = "test-rates"
    NOISE_PRESETS[name] = dataclasses.replace(
        NOISE_PRESETS["mems"], gps_rate_hz=gps_hz, baro_rate_hz=baro_hz, mag_rate_hz=mag_hz
    )
    try:
        yield name
    finally:
        del NOISE_PRESETS[name]


def _both(
    **flight: Any,
) -> tuple[FlightResult, FlightResult, list[int], list[int], dict[str, int]]:
    """The flight with the stretch on and off: both results, both meters' call counts,
    and the stretches' stop reasons counted (one a stretch, ``readings_to_python`` too)."""
    with _stretch(True) as (made_on, stops):
        on = fly(**flight)
    with _stretch(False) as (made_off, _):
        off = fly(**flight)
    calls = [[int(m[M_CALLS]) for m in made] for made in (made_on, made_off)]
    return on, off, calls[0], calls[1], stops


@settings(max_examples=25, deadline=None)
@given(
    path=st.sampled_from(["T1", "T2", "T3", "T4", "T1F", "BRAKE"]),
    variant=st.sampled_from(list(Variant)),
    preset=st.sampled_from(["paper", "tuned"]),
    seed=st.integers(0, 10_000),
    rates=st.one_of(
        st.none(),
        st.tuples(
            st.sampled_from([3.0, 7.0, 10.0]),
            st.sampled_from([5.0, 13.0, 25.0]),
            st.sampled_from([9.0, 20.0, 50.0]),
        ),
    ),  # fmt: skip
    limit_m=st.sampled_from([100.0, 0.3, 0.05]),
    options=st.sampled_from([{}, {"at_rest": True}, {"lookahead_s": 0.3}, {"duration_s": 3.0}]),
)
def test_a_flight_with_the_stretch_is_the_flight_without_it(
    path: str, variant: Variant, preset: str, seed: int,
    rates: tuple[float, float, float] | None, limit_m: float, options: dict[str, Any],
) -> None:  # fmt: skip
    """Paths, laws, presets, seeds, aiding rates (the stretch stops at each aiding
    sample), divergence limits (a flight that ends early), at rest, look-ahead, short."""
    base = get_preset(preset)
    prm = dataclasses.replace(base, sim=dataclasses.replace(base.sim, diverged_error_m=limit_m))
    with _sensor_rates(*(rates or (10.0, 25.0, 50.0))) as noise:
        on, off, calls_on, calls_off, stops = _both(
            trajectory=path, variant=variant, preset=prm, seed=seed, estimator="ekf",
            noise=noise if rates else "mems", **options,
        )  # fmt: skip
    ran = sum(stops.values())
    assert _difference(on, off) is None
    assert calls_on == calls_off and sum(calls_on) > 0
    if "lookahead_s" not in options:  # (the look-ahead supervisor is not in the stretch)
        assert ran > 0 or on.exit_status is not run_module.ExitStatus.COMPLETE


def test_the_stretch_runs_most_steps_of_an_ekf_flight_and_none_of_a_truth_flight(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The stretch is not a path a test can miss: it flies nearly all of T2's EKF steps
    (IMU-only and aiding steps alike), in a few calls, and none of a true-state flight's."""
    flown: list[int] = []
    run = stretch.Stretcher.run

    def counted(self: stretch.Stretcher, j: int, given: np.ndarray) -> Any:
        out = run(self, j, given)
        flown.append(out[0])
        return out

    monkeypatch.setattr(stretch.Stretcher, "run", counted)
    with _stretch(True) as (_, stops):
        res = fly("T2", Variant.DUAL, get_preset("paper"), 0, estimator="ekf")
    assert sum(flown) > 0.95 * len(res.log.t) and len(flown) < 30, (sum(flown), len(flown))
    with _stretch(True) as (_, stops):
        fly("T2", Variant.DUAL, get_preset("paper"), 0, estimator="truth")
    assert not stops


def test_a_custom_law_in_python_is_counted_on_the_controller_meter() -> None:
    """A law in Python has no compiled work: its calls are timed around it, one a step."""
    choice = LawChoice.parse("examples.my_law:MyLaw")
    with _stretch(True) as (made, stops):
        res = fly("T2", choice, get_preset("paper"), 0, estimator="ekf", duration_s=2.0)
    assert not stops  # no compiled law to run: the stretch stands aside
    calls = [int(m[M_CALLS]) for m in made]
    assert max(calls) >= len(res.log.t) and res.cpu_ms > 0.0


def test_a_meter_counts_each_charged_call_and_rewinds() -> None:
    meter = new_meter()
    t0 = now_ns(meter)
    charge(meter, t0)
    charge(meter, now_ns(meter))
    assert meter[M_CALLS] == 2 and meter[M_NS] >= 0
    ns = int(meter[M_NS])
    charge(meter, now_ns(meter))
    rewind(meter, ns, 2)
    assert meter[M_CALLS] == 2 and meter[M_NS] == ns


@pytest.mark.parametrize("path", ["T2", "T3"])
def test_the_committed_flights_repeat_with_the_stretch(path: str) -> None:
    """The campaigns' default flight (switched law, paper preset, EKF) on and off."""
    on, off, calls_on, calls_off, stops = _both(
        trajectory=path, variant=Variant.DUAL, preset=get_preset("paper"), seed=1,
        estimator="ekf",
    )  # fmt: skip
    assert _difference(on, off) is None and calls_on == calls_off and sum(stops.values()) > 0


def test_a_vehicle_resting_after_a_ground_strike_stays_in_the_kernel() -> None:
    """T3 on the paper preset strikes the ground and rests there for its last 1.7 s:
    the touchdown is Python's (its impact reaches the sensors), the resting steps after
    it are the kernel's, and the flight is the same either way."""
    on, off, calls_on, calls_off, stops = _both(
        trajectory="T3", variant=Variant.DUAL, preset=get_preset("paper"), seed=0,
        estimator="ekf",
    )  # fmt: skip
    resting = int(np.sum(on.log.state[1:, 2] >= 0.0))
    assert resting > 100  # [steps] on the ground
    assert stops.get("touchdown", 0) == 1, stops  # once, at the strike; never while resting
    assert _difference(on, off) is None and calls_on == calls_off


def test_steps_with_aiding_readings_stay_in_the_kernel() -> None:
    """The kernel makes and fuses a step's GPS, baro and mag readings itself: it stops
    a few times a flight (a new Q, the first readings), not at every aiding step
    (20 Hz of T2's 21 s), and the flight is the same."""
    on, off, calls_on, calls_off, stops = _both(
        trajectory="T2", variant=Variant.DUAL, preset=get_preset("paper"), seed=0,
        estimator="ekf",
    )  # fmt: skip
    assert sum(stops.values()) < 20, stops
    assert _difference(on, off) is None and calls_on == calls_off


@pytest.mark.parametrize("rates", [(10.0, 25.0, 50.0), (50.0, 50.0, 50.0)])
def test_readings_the_kernel_made_but_cannot_fuse_go_to_python_s_estimator(
    rates: tuple[float, float, float],
) -> None:
    """At these rates a new IMU step (0.01 s, computed anew) first meets its Q at an
    aiding step (with a GPS fix at 50 Hz): the kernel has made that step's readings and
    stops at the prediction (q_miss), and Python's estimator ingests the readings it
    hands over. The flight is the same."""
    with _sensor_rates(*rates) as noise:
        on, off, calls_on, calls_off, stops = _both(
            trajectory="T2", variant=Variant.DUAL, preset=get_preset("paper"), seed=0,
            estimator="ekf", noise=noise,
        )  # fmt: skip
    assert stops.get("readings_to_python", 0) >= 1, stops
    assert _difference(on, off) is None and calls_on == calls_off


def test_the_kernel_leaves_repeated_or_non_finite_readings_to_the_stuck_checks() -> None:
    """A baro or mag reading equal to its sensor's last one (a StuckCheck's case), or not
    finite (the estimator's), is not the kernel's to fuse."""
    nan = math.nan
    b, mg = np.array([1.5]), np.array([0.2, 0.0, 0.4])
    assert stretch._takes(b, mg, np.array([nan]), np.full(3, nan))  # the first readings
    assert stretch._takes(b, mg, np.array([1.4]), np.array([0.2, 0.0, 0.41]))
    assert not stretch._takes(b, mg, np.array([1.5]), np.array([0.2, 0.1, 0.4]))
    assert not stretch._takes(b, mg, np.array([1.4]), mg.copy())
    assert not stretch._takes(np.array([nan]), mg, np.array([1.4]), np.full(3, nan))
    assert not stretch._takes(b, np.array([0.2, math.inf, 0.4]), np.array([1.4]), mg)


def test_a_gps_rejected_for_its_timeout_resets_in_the_kernel_as_in_python(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A gate so tight that nearly every update fails it: GPS stays rejected for
    gps_reset_s, and the kernel resets position and velocity onto the fix (the same
    compiled gps_timeout and gps_reset the estimator runs). The flight is the same."""
    base = get_preset("paper")
    tight = dataclasses.replace(
        base, estimator=dataclasses.replace(base.estimator, gate_probability=0.05)
    )
    resets: list[int] = []
    take_back = ekf_module.ErrorStateEKF.fusions_take_back

    def counted(self: ekf_module.ErrorStateEKF, rec: np.ndarray) -> None:
        resets.append(int(rec[ekf_module.R_RESETS]))
        take_back(self, rec)

    monkeypatch.setattr(ekf_module.ErrorStateEKF, "fusions_take_back", counted)
    on, off, calls_on, calls_off, _ = _both(
        trajectory="T2", variant=Variant.DUAL, preset=tight, seed=0, estimator="ekf"
    )
    assert sum(resets) >= 1 and on.rejected["gps"] > 100, (resets, on.rejected)
    assert _difference(on, off) is None and calls_on == calls_off
