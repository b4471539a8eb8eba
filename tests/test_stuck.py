"""Stuck sensors and the land detector without sockets: the checks as plain classes, then the
real estimator on the simulated sensors of a vehicle moving along a known path, with the
vehicle's own failure injection (:class:`sim.failures.Failures`) freezing one sensor.

What must hold: a reading frozen while the estimate predicts it moves is found within
the window and a little more, and left out from then on (the filter is never reset onto
a frozen GPS fix); a frozen reading that agrees with the estimate (a vehicle at rest) is
never called stuck; the first changing reading frees the sensor. The land detector lands
a vehicle whose height estimate is metres off once the ground carries it (low thrust, no
vertical speed, no rotation), and never one that hovers, sinks or spins.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.control.rotation import euler_to_quat
from autopilot.control.types import State
from autopilot.estimation.estimator import Estimator
from autopilot.estimation.stuck import StuckCheck
from autopilot.flight.land_detector import LANDED_FOR_S, LandDetector
from autopilot.flight.manager import FlightManager
from autopilot.flight.modes import Mode, Request
from autopilot.safety.sensor_data import SensorData
from mavcontract.presets import NOISE_PRESETS, get_preset
from mavcontract.udp import mavlink as M
from sim.failures import Failures
from sim.run import to_measurement
from sim.sensors import SensorSuite
from sim.vehicle import hover_state

PAPER = get_preset("paper")
MEMS = NOISE_PRESETS["mems"]
EP = PAPER.estimator
G = PAPER.vehicle.gravity_m_s2
TS = PAPER.sim.ts_s
SPIN_FROM_S = 3.0  # after the alignment (align_s)
UNIT = {"gps": M.FAILURE_UNIT_SENSOR_GPS, "baro": M.FAILURE_UNIT_SENSOR_BARO,
        "mag": M.FAILURE_UNIT_SENSOR_MAG}  # fmt: skip


# -- StuckCheck ---------------------------------------------------------------------------
def _run(check: StuckCheck, readings: list[float], predicted: list[float]) -> list[bool]:
    """One reading and prediction every 0.1 s; whether each reading was left out."""
    return [check.update(0.1 * k, np.array([z]), lambda h=h: np.array([h]))
            for k, (z, h) in enumerate(zip(readings, predicted, strict=True))]  # fmt: skip


@pytest.mark.parametrize(("msg", "readings", "predicted", "first_out"), [
    ("frozen while the prediction moves 1 m/s: out once the 1 s window is over",
     [2.0] * 20, [0.1 * k for k in range(20)], 10),
    ("frozen at rest (a noiseless sensor): never out",
     [2.0] * 20, [0.0] * 20, None),
    ("frozen, the prediction moving 0.04 m in all: under the 0.5 m asked, never out",
     [2.0] * 20, [0.002 * k for k in range(20)], None),
    ("changing every reading while the prediction moves: never out",
     [0.1 * k for k in range(20)], [0.1 * k for k in range(20)], None),
    ("frozen from the 5th reading: the window counts from there",
     [0.1 * min(k, 4) for k in range(20)], [0.1 * k for k in range(20)], 14),
])  # fmt: skip
def test_a_reading_is_stuck_only_when_frozen_while_predicted_to_move(
    msg: str, readings: list[float], predicted: list[float], first_out: int | None
) -> None:
    out = _run(StuckCheck("baro", 1.0, 0.5, "m"), readings, predicted)
    first = out.index(True) if True in out else None
    assert first == first_out, msg
    if first is not None:
        assert all(out[first:]), msg  # latched while the value stays frozen


def test_the_first_changing_reading_frees_the_sensor_and_both_changes_are_told() -> None:
    check = StuckCheck("GPS", 1.0, 1.0, "m")
    out = _run(check, [5.0] * 15 + [5.3, 5.6], [0.2 * k for k in range(17)])
    assert out[10:15] == [True] * 5 and out[15:] == [False, False]
    (stuck, since, text), (free, t_free, _) = check.take()
    assert stuck and since == 0.0 and not free and t_free == pytest.approx(1.5)
    assert text.startswith("GPS stuck: same for 1.0 s") and len(text) <= 50
    assert check.take() == []


@given(st.lists(st.floats(-1e3, 1e3), min_size=2, max_size=60, unique=True),
       st.floats(0.0, 10.0))  # fmt: skip
def test_a_sensor_whose_readings_all_differ_is_never_stuck(zs: list[float], rate: float) -> None:
    check = StuckCheck("mag", 0.2, 0.01, "G")
    assert not any(_run(check, zs, [rate * k for k in range(len(zs))]))
    assert check.take() == []


def test_a_frozen_sensor_counts_as_silent_since_its_value_froze() -> None:
    data = SensorData()
    for k in range(31):
        for kind in ("gps", "baro", "mag"):
            data.seen(kind, 0.1 * k)
    data.freeze("baro", True, 2.0)  # found at 3.0 s, frozen since 2.0 s
    for kind in ("gps", "baro", "mag"):
        data.seen(kind, 3.1)  # what the baro sends now says nothing new
    assert data.silent_s("baro", 3.2) == pytest.approx(1.2)
    assert data.update(3.2, 1.0) == [("baro", True)] and data.missing() == ("baro",)
    data.freeze("baro", False, 3.3)
    data.seen("baro", 3.3)
    assert data.update(3.3, 1.0) == [("baro", False)] and data.missing() == ()


# -- the estimator on the simulated sensors -------------------------------------------------
Told = list[tuple[float, str, bool]]


def _fly_by(kind: str, velocity_ned: tuple[float, float, float], yaw_rate: float = 0.0,
            t_stuck: float = 4.0, t_ok: float = math.inf, seconds: float = 14.0,
            ) -> tuple[Estimator, Told, np.ndarray, np.ndarray]:  # fmt: skip
    """The estimator on a level vehicle moving at ``velocity_ned`` [m/s] from 3 m up and,
    aligned, turning at ``yaw_rate`` [rad/s] from t = 3 s (no acceleration: the IMU reads
    gravity alone; the alignment takes a mean rate for the gyro bias), its
    ``kind`` stuck from ``t_stuck`` (and back at ``t_ok``): the estimator, what it told
    (t, kind, stuck), the last true state and the last estimate (13,)."""
    sensors, est, failures = SensorSuite(MEMS, np.random.default_rng(7)), Estimator(
        MEMS, EP, G), Failures()  # fmt: skip
    v = np.array(velocity_ned)
    told: Told = []
    truth, state = hover_state(), None
    for k in range(int(round(seconds / TS))):
        t = k * TS
        if t_stuck <= t < t_stuck + TS / 2 or t_ok <= t < t_ok + TS / 2:
            failures.command(UNIT[kind], M.FAILURE_TYPE_STUCK if t < t_ok else
                             M.FAILURE_TYPE_OK, 0)  # fmt: skip
        truth = hover_state(np.array([0.0, 0.0, -3.0]) + v * t)
        truth[3:6] = v
        turning = t >= SPIN_FROM_S
        truth[6:10] = euler_to_quat(0.0, 0.0, yaw_rate * max(0.0, t - SPIN_FROM_S))
        truth[12] = yaw_rate if turning else 0.0
        readings = failures.readings(sensors.sample(t, truth, np.array([0.0, 0.0, -G])))
        est.push_all([to_measurement(r) for r in readings])
        state = est.step(t)
        told += [(t, kind_, stuck) for kind_, stuck, _, _ in est.stuck_news()]
    assert state is not None
    return est, told, truth, state.vector


def test_a_gps_frozen_in_flight_is_dropped_and_never_reset_onto() -> None:
    # 3 m/s north and 1 m/s up; the GPS freezes at t = 4 s and stays frozen 10 s, twice
    # the time after which a rejected GPS is reset onto (gps_reset_s)
    est, told, truth, x = _fly_by("gps", (3.0, 0.0, -1.0))
    t_found = told[0][0]
    assert told == [(t_found, "gps", True)]
    assert 4.0 + EP.stuck_window_s <= t_found < 4.0 + EP.stuck_window_s + 0.5
    assert est.ekf.stats["gps"].resets == 0  # the filter was never put on the frozen fix
    assert abs(x[2] - truth[2]) < 0.5  # height on the baro
    assert np.linalg.norm(x[0:2] - truth[0:2]) < 5.0  # dead reckoning, not 30 m back
    assert est.healthy  # the frozen GPS is not tested: nothing fails


def test_a_frozen_gps_that_agrees_with_the_estimate_is_not_stuck() -> None:
    est, told, truth, x = _fly_by("gps", (0.0, 0.0, 0.0))  # at rest: the frozen fix is right
    # (it holds the noise of one fix: within 4 sigma of it)
    assert told == [] and est.healthy
    assert np.linalg.norm(x[0:2] - truth[0:2]) < 4.0 * math.sqrt(2.0) * MEMS.gps_pos_noise_m


def test_a_gps_moving_again_is_taken_back() -> None:
    est, told, truth, x = _fly_by("gps", (3.0, 0.0, 0.0), t_ok=7.0, seconds=16.0)
    assert [(k, s) for _, k, s in told] == [("gps", True), ("gps", False)]
    assert told[1][0] == pytest.approx(7.0, abs=0.15)  # the first new fix
    assert np.linalg.norm(x[0:3] - truth[0:3]) < 1.0 and est.healthy  # fused again


def test_a_baro_frozen_in_a_climb_leaves_the_height_to_gps() -> None:
    est, told, truth, x = _fly_by("baro", (0.0, 0.0, -1.0))
    assert [(k, s) for _, k, s in told] == [("baro", True)]
    assert told[0][0] < 4.0 + EP.stuck_window_s + 0.5
    assert abs(x[2] - truth[2]) < 1.0 and est.healthy


def test_a_mag_frozen_in_a_turn_leaves_the_heading_to_the_gyros() -> None:
    est, told, truth, x = _fly_by("mag", (0.0, 0.0, 0.0), yaw_rate=0.3)
    assert [(k, s) for _, k, s in told] == [("mag", True)]
    assert told[0][0] < 4.0 + EP.stuck_window_s + 0.5
    yaw_est, yaw_true = State(x).euler()[2], State(truth).euler()[2]
    assert abs(math.remainder(yaw_est - yaw_true, 2 * math.pi)) < math.radians(5.0)
    assert est.healthy


# -- the land detector ----------------------------------------------------------------------
@pytest.mark.parametrize(("msg", "alt", "v_down", "rate", "share", "landed"), [
    ("on the ground, estimate says ground", 0.05, 0.0, 0.0, 0.9, True),
    ("on the ground, estimate 3 m high, rotors carry a third", 3.0, 0.0, 0.0, 0.3, True),
    ("hovering at 3 m", 3.0, 0.0, 0.0, 1.0, False),
    ("estimate says ground, still sinking", 0.05, 0.6, 0.0, 0.9, False),
    ("low thrust but sinking (a fall)", 3.0, 2.0, 0.0, 0.3, False),
    ("low thrust, still, but spinning 1 rad/s", 3.0, 0.0, 1.0, 0.3, False),
])  # fmt: skip
def test_land_detector(msg: str, alt: float, v_down: float, rate: float, share: float,
                       landed: bool) -> None:  # fmt: skip
    det = LandDetector()
    w = np.array([0.0, 0.0, rate])
    seen = [det.update(k * TS, alt, v_down, w, share) for k in range(int(2 * LANDED_FOR_S / TS))]
    assert (True in seen) == landed, msg
    if landed:  # after LANDED_FOR_S of it, not before
        assert seen.index(True) == pytest.approx(LANDED_FOR_S / TS, abs=1), msg


def test_a_break_in_the_conditions_restarts_the_count() -> None:
    det, w = LandDetector(), np.zeros(3)
    assert not any(det.update(k * TS, 2.0, 0.0, w, 0.3) for k in range(80))
    assert not det.update(0.8, 2.0, 0.5, w, 0.3)  # a bounce
    assert not any(det.update(0.8 + k * TS, 2.0, 0.0, w, 0.3) for k in range(1, 90))


def test_land_with_a_high_estimate_descends_on_until_the_ground_carries_it() -> None:
    # The estimate says 0.4 m while the vehicle stands on the ground (a GPS-only height):
    # the LAND reference flies out, and its 0.3 m below the estimated ground leaves the
    # rotors most of the weight; it keeps going down, the thrust falls (the position
    # loop, kp,z of the paper, against a vehicle that cannot sink) and it lands.
    fm = FlightManager(2.5, 5.0, 3.0)
    kp = PAPER.euler.kp_z
    held = State.of([0.0, 0.0, -0.4], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    fm.request(Request.TAKEOFF, 0.0, held)
    fm.request(Request.LAND, 0.0, held)
    assert fm.mode is Mode.LAND
    deepest, t, landed_at = -math.inf, 0.0, None
    while t < 30.0 and landed_at is None:
        ref, rep = fm.reference(t, held)
        if rep.landed:
            landed_at = t
            break
        deepest = max(deepest, float(ref.x[2]))
        fm.thrust_share = max(0.0, 1.0 - kp * (float(ref.x[2]) - float(held.x[2])) / G)
        t += TS
    assert landed_at is not None and fm.mode is Mode.STANDBY
    assert deepest > 0.3 + 0.5  # on below the 0.3 m the plan presses to
    print(
        f"landed {landed_at:.2f} s after LAND with the estimate 0.4 m high; the reference "
        f"went {deepest:.2f} m below the estimated ground"
    )
