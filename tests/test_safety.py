"""The safety tables as plain classes: every pre-arm refusal, every failsafe, the battery.

Table-driven (one row per check or failsafe, with a message); the same code
runs in ``autopilot serve``, whose wiring ``test_failsafe_sitl.py`` checks
over UDP.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from autopilot.flight.modes import Mode, Request, next_mode
from autopilot.parameters import ParameterStore
from autopilot.safety.failsafe import RULES, Action, FailsafeMachine, Inputs
from autopilot.safety.guard import GCS_WALL_FLOOR_S, SafetyGuard, gcs_silence
from autopilot.safety.prearm import CHECKS, ArmState, failures, first_failure
from autopilot.supervisor import Variant
from mavcontract.presets import PARAMETERS, BatteryParams, SafetyParams, get_preset
from sim.battery import Battery

GOOD = ArmState(sensors_up=True, aligned=True, converged=True, worst_ratio=0.3, ratio_limit=1.0,
                gps_fix=3, mission_problem=None, battery=0.9, battery_low=0.15)  # fmt: skip

# (message, check name, what breaks it, words the refusal must say)
PREARM = [
    ("sim link down", "sim_link", {"sensors_up": False}, "sim link down"),
    ("estimator not aligned", "aligned", {"aligned": False}, "not aligned"),
    ("estimator not converged", "converged", {"converged": False}, "not converged"),
    ("innovation over the limit", "innovations", {"worst_ratio": 1.7}, "unhealthy"),
    ("NaN innovation", "innovations", {"worst_ratio": math.nan}, "unhealthy"),
    ("2D fix only", "gps_fix", {"gps_fix": 2}, "no 3D GPS fix"),
    ("no GPS at all", "gps_fix", {"gps_fix": 0}, "no 3D GPS fix"),
    ("baro and mag stopped", "sensor_data", {"missing": ("baro", "mag")}, "no baro, mag data"),
    ("GPS stuck, mag stopped", "sensor_data", {"missing": ("gps", "mag"), "stuck": ("gps",)},
     "GPS stuck, no mag data"),
    ("mission invalid", "mission", {"mission_problem": "item 3: too far"}, "mission invalid"),
    ("battery under BAT_LOW_THR", "battery", {"battery": 0.1}, "battery low"),
    ("no battery status yet", "battery", {"battery": None}, "no battery status"),
]  # fmt: skip


def test_healthy_vehicle_may_arm() -> None:
    assert first_failure(GOOD) is None and failures(GOOD) == []


@pytest.mark.parametrize(("msg", "name", "change", "words"), PREARM)
def test_prearm_refusal(msg: str, name: str, change: dict[str, object], words: str) -> None:
    state = dataclasses.replace(GOOD, **change)  # type: ignore[arg-type]
    failed = failures(state)
    assert [n for n, _ in failed] == [name], msg
    why = first_failure(state)
    assert why is not None and words in why, msg


def test_every_prearm_check_has_a_case() -> None:
    assert {name for name, _ in CHECKS} == {row[1] for row in PREARM}


def test_first_failure_follows_table_order() -> None:
    state = dataclasses.replace(GOOD, aligned=False, gps_fix=0, sensors_up=False)
    assert first_failure(state) == "no sensor data (sim link down)"
    assert [n for n, _ in failures(state)] == ["sim_link", "aligned", "gps_fix"]


# -- failsafes -------------------------------------------------------------------
NOMINAL = Inputs(t=0.0, gcs_silent_s=0.5, sensors_silent_s=0.0, worst_ratio=0.2,
                 distance_m=10.0, altitude_m=5.0, battery=0.8, in_offboard=True,
                 offboard_age_s=0.05)  # fmt: skip
S = ParameterStore(get_preset("paper"), Variant.DUAL).preset  # the defaults

# (message, rule, trigger inputs, delay [s], action, words, recovers)
FAILSAFES = [
    ("GCS heartbeats stop", "gcs_link", {"gcs_silent_s": 10.5}, 0.0, Action.RTL,
     "GCS link lost", True),
    ("HIL_SENSOR stops", "sensors", {"sensors_silent_s": 1.5}, 0.0, Action.LAND,
     "sensor link lost", True),
    ("innovations over the limit", "estimator", {"worst_ratio": 3.0}, 1.0, Action.LAND,
     "estimator failure", True),
    ("GPS fixes stop", "gps", {"gps_silent_s": 1.5}, 0.0, Action.LAND, "GPS lost", True),
    ("too far from home", "geofence", {"distance_m": 1200.0}, 0.0, Action.HOLD, "geofence", True),
    ("too high", "geofence", {"altitude_m": 130.0}, 0.0, Action.HOLD, "geofence", True),
    ("offboard setpoints stop", "offboard", {"offboard_age_s": 1.2}, 0.0, Action.HOLD,
     "offboard lost", True),
    ("battery 14 %", "battery_low", {"battery": 0.14}, 0.0, Action.WARN, "battery low", False),
    ("battery 6 %", "battery_critical", {"battery": 0.06}, 0.0, Action.RTL, "battery critical",
     False),
    ("battery 4 %", "battery_emergency", {"battery": 0.04}, 0.0, Action.LAND,
     "battery emergency", False),
]  # fmt: skip


def _only(changes: list, rule: str) -> list:  # type: ignore[type-arg]
    return [c for c in changes if c.rule == rule]


@pytest.mark.parametrize(("msg", "rule", "change", "delay", "action", "words", "recovers"),
                         FAILSAFES)  # fmt: skip
def test_failsafe(msg: str, rule: str, change: dict[str, float], delay: float, action: Action,
                  words: str, recovers: bool) -> None:  # fmt: skip
    fs = FailsafeMachine()
    # Given: nominal flight, nothing happens
    assert fs.update(NOMINAL, S) == [], msg
    # When the condition appears, it triggers after its delay, once
    bad = dataclasses.replace(NOMINAL, t=1.0, **change)  # type: ignore[arg-type]
    first = _only(fs.update(bad, S), rule)
    if delay > 0:
        assert first == [], f"{msg}: triggered before its {delay} s"
        early = dataclasses.replace(bad, t=1.0 + 0.5 * delay)
        assert _only(fs.update(early, S), rule) == [], msg
        first = _only(fs.update(dataclasses.replace(bad, t=1.0 + delay), S), rule)
    assert len(first) == 1 and first[0].triggered and first[0].action is action, msg
    assert words in first[0].text, msg
    assert _only(fs.update(dataclasses.replace(bad, t=5.0), S), rule) == [], "triggers once"
    # Then: recovery is announced (links, estimator, fence) or latched (battery)
    back = _only(fs.update(dataclasses.replace(NOMINAL, t=6.0), S), rule)
    if recovers:
        assert len(back) == 1 and not back[0].triggered, msg
        assert rule not in fs.active
    else:
        assert back == [] and rule in fs.active, msg


def test_every_rule_has_a_case() -> None:
    assert {r.name for r in RULES} == {row[1] for row in FAILSAFES}


def test_offboard_loss_stays_until_the_stream_is_back() -> None:
    """Given an offboard loss, When the failsafe has taken the vehicle out of OFFBOARD
    (the stream still silent), Then it stays active (OFFBOARD is refused) until
    setpoints stream again; COM_OBL_RC_ACT picks the action."""
    fs = FailsafeMachine()
    lost = dataclasses.replace(NOMINAL, t=1.0, offboard_age_s=1.5)
    assert _only(fs.update(lost, S), "offboard")[0].action is Action.HOLD
    out_of_it = dataclasses.replace(lost, t=2.0, in_offboard=False, offboard_age_s=2.5)
    assert _only(fs.update(out_of_it, S), "offboard") == [] and "offboard" in fs.active
    back = dataclasses.replace(out_of_it, t=3.0, offboard_age_s=0.1)
    assert not _only(fs.update(back, S), "offboard")[0].triggered
    # not in OFFBOARD, no stream: nothing to lose
    quiet = dataclasses.replace(NOMINAL, in_offboard=False, offboard_age_s=math.inf)
    assert _only(FailsafeMachine().update(quiet, S), "offboard") == []
    for code, action in ((3, Action.RTL), (4, Action.LAND), (5, Action.HOLD), (0, Action.HOLD)):
        prm = dataclasses.replace(
            S, safety=dataclasses.replace(S.safety, offboard_loss_action=code)
        )
        assert _only(FailsafeMachine().update(lost, prm), "offboard")[0].action is action


def test_estimator_blip_shorter_than_the_delay_does_not_trigger() -> None:
    fs = FailsafeMachine()
    for k in range(30):  # 0.9 s over the limit, then fine, then 0.9 s again
        ratio = 3.0 if (k % 15) < 9 else 0.1
        inp = dataclasses.replace(NOMINAL, t=0.1 * k, worst_ratio=ratio)
        assert _only(fs.update(inp, S), "estimator") == []


def test_battery_levels_escalate_and_disabled_fence_never_triggers() -> None:
    fs = FailsafeMachine()
    off = dataclasses.replace(S, safety=dataclasses.replace(S.safety, fence_hor_m=0.0,
                                                            fence_ver_m=0.0))  # fmt: skip
    seen = []
    for k, level in enumerate([0.2, 0.14, 0.1, 0.069, 0.049, 0.0]):
        inp = dataclasses.replace(NOMINAL, t=float(k), battery=level, distance_m=1e5,
                                  altitude_m=1e4)  # fmt: skip
        seen += [c.rule for c in fs.update(inp, off)]
    assert seen == ["battery_low", "battery_critical", "battery_emergency"]
    assert fs.strongest is Action.LAND


def test_gcs_silence_needs_a_first_heartbeat_and_the_wall_floor() -> None:
    assert gcs_silence(50.0, None, 100.0) is None  # never heard a GCS: no link to lose
    assert gcs_silence(50.0, 30.0, GCS_WALL_FLOOR_S - 0.1) == 0.0  # 1 Hz GCS at high speed-up
    assert gcs_silence(50.0, 30.0, GCS_WALL_FLOOR_S) == pytest.approx(20.0)


# -- the guard: failsafe actions become mode requests, never a downgrade ----------
class _FakeAutopilot:
    """The attributes of :class:`autopilot.core.Autopilot` the guard reads and calls."""

    def __init__(self, mode: Mode) -> None:
        self.armed, self.mode, self.t_arm = True, mode, 0.0
        self.manager = object()
        self.estimate = None
        self.requests: list[Request] = []

    def request(self, req: Request, t: float) -> str | None:
        new = next_mode(self.mode, req)
        if new is None:
            return "not possible"
        self.requests.append(req)
        self.mode = new
        return None

    def disarm(self) -> None:
        self.armed = False


@pytest.fixture
def guard() -> SafetyGuard:
    return SafetyGuard(ParameterStore(get_preset("paper"), Variant.DUAL))


# (message, mode flying, inputs, mode after, requests made)
GUARD = [
    ("GCS loss in a mission: return", Mode.MISSION, {"gcs_silent_s": 11.0}, Mode.RTL,
     [Request.RTL]),
    ("GCS loss while landing: keep landing", Mode.LAND, {"gcs_silent_s": 11.0}, Mode.LAND, []),
    ("fence in a mission: hold", Mode.MISSION, {"distance_m": 2000.0}, Mode.HOLD,
     [Request.HOLD]),
    ("fence while returning: keep returning", Mode.RTL, {"distance_m": 2000.0}, Mode.RTL, []),
    ("battery critical in hold: return", Mode.HOLD, {"battery": 0.06}, Mode.RTL, [Request.RTL]),
    ("battery emergency in hold: land (critical first)", Mode.HOLD, {"battery": 0.04}, Mode.LAND,
     [Request.RTL, Request.LAND]),
    ("battery low only warns", Mode.MISSION, {"battery": 0.12}, Mode.MISSION, []),
    ("sensor loss in takeoff: land", Mode.TAKEOFF, {"sensors_silent_s": 2.0}, Mode.LAND,
     [Request.LAND]),
]  # fmt: skip


@pytest.mark.parametrize(("msg", "mode", "change", "after", "requests"), GUARD)
def test_guard_actions(guard: SafetyGuard, msg: str, mode: Mode, change: dict[str, float],
                       after: Mode, requests: list[Request]) -> None:  # fmt: skip
    ap = _FakeAutopilot(mode)
    notices = guard.step(ap, dataclasses.replace(NOMINAL, t=3.0, **change))  # type: ignore[arg-type]
    assert ap.mode is after and ap.requests == requests, msg
    assert notices and all(n.text.startswith("Failsafe: ") for n in notices), msg
    assert all(len(n.text) <= 50 for n in notices)


def test_guard_blocks_less_safe_requests_until_the_link_returns(guard: SafetyGuard) -> None:
    ap = _FakeAutopilot(Mode.MISSION)
    guard.step(ap, dataclasses.replace(NOMINAL, t=20.0, gcs_silent_s=10.5))
    assert ap.mode is Mode.RTL
    assert guard.blocks(Request.MISSION) is not None
    assert guard.blocks(Request.HOLD) is not None
    assert guard.blocks(Request.LAND) is None  # more severe: always allowed
    cleared = guard.step(ap, dataclasses.replace(NOMINAL, t=21.0, gcs_silent_s=0.2))
    assert [n.text for n in cleared] == ["GCS link regained"]
    assert guard.blocks(Request.MISSION) is None


def test_guard_disarms_without_takeoff(guard: SafetyGuard) -> None:
    ap = _FakeAutopilot(Mode.STANDBY)
    limit = SafetyParams().disarm_preflight_s
    assert guard.step(ap, dataclasses.replace(NOMINAL, t=limit - 0.01)) == []
    assert ap.armed
    notices = guard.step(ap, dataclasses.replace(NOMINAL, t=limit))
    assert not ap.armed and notices[0].kind == "disarm"


def test_failsafe_parameters_are_px4_named_and_in_range() -> None:
    store = ParameterStore(get_preset("paper"), Variant.DUAL)
    for d in (d for d in PARAMETERS if d.group == "safety"):
        assert len(d.name) <= 16
        assert store.get(d.name) == d.default and d.lo <= d.default <= d.hi
    assert store.get("COM_DL_LOSS_T") == 10.0 and store.get("COM_DISARM_PRFLT") == 10.0
    assert (store.get("BAT_LOW_THR"), store.get("BAT_CRIT_THR"),
            store.get("BAT_EMERGEN_THR")) == (0.15, 0.07, 0.05)  # fmt: skip
    assert store.set("NAV_DLL_ACT", 4) is not None  # no such action


# -- the battery -------------------------------------------------------------------
def test_battery_drains_by_rotor_power() -> None:
    prm = BatteryParams()
    veh = get_preset("paper").vehicle
    hover = np.full(4, veh.hover_thrust_n / 4)
    bat = Battery(prm)
    p_hover = bat.rotor_power_w(hover)
    area = math.pi * prm.rotor_radius_m**2
    per_rotor = (veh.hover_thrust_n / 4) ** 1.5 / math.sqrt(2 * prm.air_density_kg_m3 * area)
    assert p_hover == pytest.approx(4 * per_rotor / prm.figure_of_merit)
    assert bat.rotor_power_w(2 * hover) == pytest.approx(2**1.5 * p_hover)  # f^1.5
    assert bat.voltage_v == pytest.approx(prm.cells * prm.cell_full_v)
    for _ in range(6000):  # 60 s of hover at 100 Hz
        bat.drain(hover, 0.01, armed=True)
    used = 60.0 * (p_hover + prm.avionics_w)
    assert bat.remaining == pytest.approx(1.0 - used / (3600.0 * prm.capacity_wh))
    assert prm.cells * prm.cell_empty_v < bat.voltage_v < prm.cells * prm.cell_full_v
    idle = Battery(prm)
    idle.drain(hover, 60.0, armed=False)  # disarmed: avionics only
    assert idle.used_j == pytest.approx(60.0 * prm.avionics_w)
    empty = Battery(prm, capacity_wh=0.01)
    empty.drain(hover, 100.0, armed=True)
    assert empty.remaining == 0.0 and empty.voltage_v == pytest.approx(prm.cells * prm.cell_empty_v)


def test_estimator_failsafe_on_the_real_ekf_after_a_gps_jump() -> None:
    # Given a vehicle at rest and the real EKF aligned on it, when every GPS fix
    # jumps 30 m north at t = 5 s, the gate rejects them: the estimator failsafe
    # triggers FS_EKF_T after the jump (plus at most one GPS period), and clears
    # once the fixes are right again.
    from types import SimpleNamespace

    from autopilot.estimation.estimator import Estimator
    from autopilot.safety.guard import worst_ratio
    from mavcontract.presets import NOISE_PRESETS
    from sim.run import to_measurement
    from sim.sensors import SensorSuite
    from sim.vehicle import Vehicle, hover_state

    paper, mems = get_preset("paper"), NOISE_PRESETS["mems"]
    veh = Vehicle(paper.vehicle, hover_state())
    sensors = SensorSuite(mems, np.random.default_rng(3))
    est = Estimator(mems, paper.estimator, paper.vehicle.gravity_m_s2)
    ap = SimpleNamespace(estimator=est)
    fs, ts, t_jump, t_back = FailsafeMachine(), paper.sim.ts_s, 5.0, 8.0
    events: list[tuple[float, bool]] = []
    for k in range(int(10.0 / ts)):
        t = k * ts
        for r in sensors.sample(t, veh.state, veh.specific_force()):
            if r.kind == "gps" and t_jump <= t < t_back:
                r = r._replace(z=r.z + np.array([30.0, 0, 0, 0, 0, 0]))
            est.push(to_measurement(r))
        est.step(t)
        inp = dataclasses.replace(NOMINAL, t=t, worst_ratio=worst_ratio(ap))  # type: ignore[arg-type]
        events += [(t, c.triggered) for c in fs.update(inp, S) if c.rule == "estimator"]
    assert [e[1] for e in events] == [True, False], events
    reaction = events[0][0] - t_jump
    gps_period = 1.0 / mems.gps_rate_hz
    assert S.safety.ekf_fail_s <= reaction <= S.safety.ekf_fail_s + gps_period + ts, reaction
    assert events[1][0] >= t_back  # the first right fix passes the gate again
    limit = S.safety.ekf_fail_s
    print(f"estimator failsafe {reaction:.2f} s after the GPS jump (FS_EKF_T {limit:g} s)")


def test_a_resent_step_does_not_fuse_its_gps_fix_twice() -> None:
    # The vehicle re-sends a step whose reply was late (HIL_GPS included): the
    # repeated fix must not reach the estimator a second time.
    from types import SimpleNamespace

    from autopilot.core import Autopilot
    from autopilot.node import HilAnswerer
    from mavcontract.presets import NOISE_PRESETS, Home

    paper = get_preset("paper")
    ap = Autopilot(paper, Variant.DUAL, None, NOISE_PRESETS["mems"], auto_arm=False)
    answer = HilAnswerer(ap, Home())
    fix = SimpleNamespace(time_usec=100_000, lat=473977420, lon=85455940, alt=488_000, vn=0,
                          ve=0, vd=0, fix_type=3, satellites_visible=12)  # fmt: skip
    answer.gps(fix)
    answer.gps(fix)  # the same step again
    assert len(answer.pending) == 1
    answer.gps(SimpleNamespace(**{**vars(fix), "time_usec": 200_000}))
    assert len(answer.pending) == 2


def test_geofence_clears_only_a_margin_back_inside() -> None:
    # A vehicle that holds where it crossed the fence must not flap between breach
    # and clear: the failsafe clears once it is FENCE_MARGIN_M back inside.
    from autopilot.safety.failsafe import FENCE_MARGIN_M

    fs = FailsafeMachine()
    top = S.safety.fence_ver_m

    def at(t: float, alt: float) -> list[tuple[str, bool]]:
        inp = dataclasses.replace(NOMINAL, t=t, altitude_m=alt)  # type: ignore[arg-type]
        return [(c.rule, c.triggered) for c in fs.update(inp, S)]

    assert at(0.0, top + 0.2) == [("geofence", True)]
    assert at(0.1, top - 0.5 * FENCE_MARGIN_M) == []  # inside, but not by the margin: held
    assert "geofence" in fs.active
    assert at(0.2, top - 1.5 * FENCE_MARGIN_M) == [("geofence", False)]
