"""The ground-station parameters: one declaration on the preset fields, the store over it,
its file (``params.json``) and its wire (PARAM_SET types), as PX4 serves them.

The last tests start ``autopilot serve`` alone (no vehicle: the ground-station
link answers without one) on free ports and talk to it with pymavlink.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from json_values import any_json
from pymavlink import mavutil

from autopilot.flight.modes import Mode
from autopilot.parameters import ParameterStore
from autopilot.safety.failsafe import Action, Inputs
from autopilot.safety.guard import SafetyGuard
from mavcontract.presets import (
    PARAMETERS,
    PRESETS,
    FailsafeAction,
    get_preset,
    spec_of,
)
from mavcontract.streams import Variant

M = mavutil.mavlink
INT32, REAL32 = M.MAV_PARAM_TYPE_INT32, M.MAV_PARAM_TYPE_REAL32

# What ground stations and saved .params files know (as served before the one declaration):
# name, wire type, paper value, min, max[, tuned value where it differs]
CONTRACT = [
    ("BAT_CRIT_THR", REAL32, 0.07, 0.0, 0.5),
    ("BAT_EMERGEN_THR", REAL32, 0.05, 0.0, 0.5),
    ("BAT_LOW_THR", REAL32, 0.15, 0.0, 0.5),
    ("COM_DISARM_PRFLT", REAL32, 10.0, 0.0, 300.0),
    ("COM_DL_LOSS_T", REAL32, 10.0, 1.0, 300.0),
    ("COM_LOW_BAT_ACT", INT32, 2.0, 0.0, 3.0),
    ("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0),  # PX4's default and range
    ("COM_OBL_RC_ACT", INT32, 0.0, 0.0, 5.0),  # PX4's codes 0-5 and default
    ("EUL_KD_ATT", REAL32, 20.0, 0.0, 200.0),
    ("EUL_KD_XY", REAL32, 0.8, 0.0, 100.0, 4.0),
    ("EUL_KD_YAW", REAL32, 10.0, 0.0, 200.0),
    ("EUL_KD_Z", REAL32, 1.0, 0.0, 100.0, 4.0),
    ("EUL_KP_ATT", REAL32, 100.0, 0.0, 2000.0),
    ("EUL_KP_XY", REAL32, 2.5, 0.0, 100.0, 6.25),
    ("EUL_KP_YAW", REAL32, 25.0, 0.0, 2000.0),
    ("EUL_KP_Z", REAL32, 3.0, 0.0, 100.0, 6.25),
    ("EUL_TILT_CMP", INT32, 0.0, 0.0, 1.0, 1.0),
    ("EUL_TILT_MAX", REAL32, 0.785, 0.05, 1.5),
    ("FS_DATA_LOSS_T", REAL32, 1.0, 0.1, 60.0),
    ("FS_EKF_ACT", INT32, 3.0, 0.0, 3.0),
    ("FS_EKF_RATIO", REAL32, 1.0, 0.1, 100.0),
    ("FS_EKF_T", REAL32, 1.0, 0.1, 60.0),
    ("FS_SENS_ACT", INT32, 3.0, 0.0, 3.0),
    ("FS_SENS_LOSS_T", REAL32, 1.0, 0.1, 60.0),
    ("GEO_KR", REAL32, 10.0, 0.0, 1000.0),
    ("GEO_KV", REAL32, 3.0, 0.0, 1000.0, 4.0),
    ("GEO_KW", REAL32, 2.0, 0.0, 1000.0),
    ("GEO_KX", REAL32, 5.0, 0.0, 1000.0, 6.25),
    ("GEO_PER_MASS", INT32, 0.0, 0.0, 1.0, 1.0),
    ("GF_ACTION", INT32, 1.0, 0.0, 3.0),
    ("GF_MAX_HOR_DIST", REAL32, 1000.0, 0.0, 100000.0),
    ("GF_MAX_VER_DIST", REAL32, 120.0, 0.0, 10000.0),
    ("LOG_MAX_FILES", INT32, 20.0, 1.0, 500.0),
    ("MIS_DIST_1WP", REAL32, 900.0, 0.0, 100000.0),
    ("MIS_DIST_WPS", REAL32, 900.0, 0.0, 100000.0),
    ("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.5, 100.0),
    ("MPC_ACC_HOR", REAL32, 3.0, 2.0, 15.0),
    ("MPC_JERK_AUTO", REAL32, 4.0, 1.0, 80.0),
    ("MPC_LAND_ALT1", REAL32, 10.0, 0.0, 122.0),
    ("MPC_LAND_ALT2", REAL32, 5.0, 0.0, 122.0),
    ("MPC_LAND_SPEED", REAL32, 0.7, 0.3, 3.0),
    ("MPC_Z_V_AUTO_DN", REAL32, 1.5, 0.5, 4.0),
    ("NAV_DLL_ACT", INT32, 2.0, 0.0, 3.0),
    ("SW_HYST", REAL32, 0.8, 0.0, 1.0),
    ("SW_JLIM", REAL32, 15.0, 0.1, 1000.0),
    ("SW_LAMBDA", REAL32, 0.1, 0.0, 10.0),
    ("SW_NW", INT32, 20.0, 1.0, 1000.0),
    ("SW_PSI_HIGH", REAL32, 0.6, 0.0, 5.0),
    ("SW_PSI_MED", REAL32, 0.4, 0.0, 5.0),
    ("SW_P_TH", REAL32, 0.65, 0.0, 5.0),
    ("SW_REARM", REAL32, 1.0, 0.0, 60.0),
    ("SW_VARIANT", INT32, 0.0, 0.0, 4.0),
    ("SW_W_JERK", REAL32, 0.3, 0.0, 1.0),
    ("SW_W_KAPPA", REAL32, 0.7, 0.0, 1.0),
    ("SYS_AUTOSTART", INT32, 0.0, 0.0, 0.0),
    ("SYS_FAILURE_EN", INT32, 0.0, 0.0, 1.0),
    ("SYS_PRESET", INT32, 0.0, 0.0, 1.0, 1.0),
]  # fmt: skip


def _store(preset: str = "paper", path: Path | None = None) -> ParameterStore:
    return ParameterStore(get_preset(preset), Variant.DUAL, path)


# -- the declaration ---------------------------------------------------------------
@pytest.mark.parametrize("row", CONTRACT, ids=[r[0] for r in CONTRACT])
def test_every_parameter_keeps_its_name_type_default_and_range(row: tuple[Any, ...]) -> None:
    name, ptype, paper, lo, hi = row[:5]
    tuned = row[5] if len(row) > 5 else paper
    for preset, value in (("paper", paper), ("tuned", tuned)):
        store = _store(preset)
        assert store.encode(name)[1] == ptype and store.limits(name) == (lo, hi), name
        assert store.get(name) == value, (preset, name)
    assert _store().spec(name).default == paper  # the declared default is the paper preset's


def test_the_list_is_the_declaration_and_nothing_else() -> None:
    assert sorted(d.name for d in PARAMETERS) == sorted(r[0] for r in CONTRACT)
    store = _store()
    assert store.names == tuple(d.name for d in PARAMETERS) and store.count == len(CONTRACT)
    assert [store.index(n) for n in store.names] == list(range(store.count))
    for d in PARAMETERS:  # each one is a field of a preset group, whose metadata says it all
        meta = spec_of(getattr(store.preset, d.group), d.field)
        assert meta["param"] == d.name and meta["description"] and len(d.name) <= 16
        assert (meta["min"], meta["max"], meta["unit"]) == (d.lo, d.hi, d.unit)
        assert d.lo <= d.default <= d.hi


def test_values_are_typed_in_the_preset() -> None:
    store = _store()
    assert store.set("NAV_DLL_ACT", 3) is None and store.set("COM_DL_LOSS_T", 4.5) is None
    assert store.preset.safety.dl_action is FailsafeAction.LAND
    assert store.preset.safety.dl_loss_s == 4.5
    assert store.set("SW_NW", 25) is None and store.preset.supervisor.window_n == 25
    assert type(store.preset.supervisor.window_n) is int
    assert store.set("EUL_TILT_CMP", 1) is None and store.preset.euler.tilt_compensation is True
    assert store.set("SW_VARIANT", 3) is None and store.variant is Variant.EULER
    assert Action is FailsafeAction  # the failsafe table speaks the declared codes


def test_the_guard_reads_the_typed_settings() -> None:
    # COM_DISARM_PRFLT set over the store changes when the guard disarms on the ground
    store = _store()
    guard = SafetyGuard(store)
    assert store.set("COM_DISARM_PRFLT", 3.0) is None

    class Grounded:  # what the guard reads of an Autopilot armed on the ground
        armed, t_arm, mode = True, 0.0, Mode.STANDBY

        def disarm(self) -> None:
            self.armed = False

    ap = Grounded()
    inp = Inputs(t=2.9, gcs_silent_s=None, sensors_silent_s=0.0, worst_ratio=0.0,
                 distance_m=0.0, altitude_m=0.0, battery=0.9)  # fmt: skip
    assert guard.step(ap, inp) == [] and ap.armed  # type: ignore[arg-type]
    notices = guard.step(ap, dataclasses.replace(inp, t=3.0))  # type: ignore[arg-type]
    assert not ap.armed and "3 s" in notices[0].text


def test_a_preset_change_reloads_the_gains_and_keeps_the_vehicle_settings() -> None:
    store = _store("paper")
    for name, value in (("GF_MAX_VER_DIST", 50.0), ("MIS_TAKEOFF_ALT", 7.0),
                        ("SW_VARIANT", 2), ("SW_P_TH", 0.5)):  # fmt: skip
        assert store.set(name, value) is None
    assert store.set("SYS_PRESET", 1) is None
    tuned = PRESETS["tuned"]
    assert store.preset.euler == tuned.euler and store.preset.geometric == tuned.geometric
    assert store.get("SW_P_TH") == tuned.supervisor.p_th  # a preset value: reloaded
    assert (store.get("GF_MAX_VER_DIST"), store.get("MIS_TAKEOFF_ALT")) == (50.0, 7.0)
    assert store.variant is Variant.ATTITUDE and store.get("SYS_PRESET") == 1


# -- the wire: PARAM_SET types ------------------------------------------------------
def _raw(i: int) -> float:
    return float(struct.unpack("<f", struct.pack("<i", i))[0])


# (message, parameter, float field, type sent, accepted)
WIRE = [
    ("float as REAL32", "SW_P_TH", 0.5, REAL32, True),
    ("float as INT32", "SW_P_TH", _raw(1), INT32, False),
    ("integer as INT32 (bytewise)", "SW_NW", _raw(25), INT32, True),
    ("integer as REAL32", "SW_NW", 25.0, REAL32, False),
    ("integer as UINT8", "NAV_DLL_ACT", _raw(1), M.MAV_PARAM_TYPE_UINT8, False),
    ("integer as REAL64", "NAV_DLL_ACT", 1.0, M.MAV_PARAM_TYPE_REAL64, False),
    ("no such type", "SW_P_TH", 0.5, 200, False),
]  # fmt: skip


@pytest.mark.parametrize(("msg", "name", "raw", "ptype", "taken"), WIRE)
def test_param_set_type_must_match(msg: str, name: str, raw: float, ptype: int,
                                   taken: bool) -> None:  # fmt: skip
    store = _store()
    before = store.get(name)
    reason = store.set_wire(name, raw, ptype)
    assert (reason is None) == taken, msg
    if not taken:
        assert reason is not None and name in reason and "sent as" in reason, msg
        assert store.get(name) == before and store.version == 0, msg
    else:
        assert store.get(name) != before and store.encode(name)[1] == ptype, msg


# -- the file ------------------------------------------------------------------------
REAL_NAMES = [d.name for d in PARAMETERS]
JSON = any_json(text=8, items=3, keys=4, leaves=8)


@st.composite
def entries(draw: st.DrawFn) -> tuple[str, Any]:
    """A parameter file entry: a real name (often with a plausible value) or any name."""
    name = draw(st.sampled_from(REAL_NAMES) | st.text(max_size=20))
    d = next((d for d in PARAMETERS if d.name == name), None)
    near = (
        st.floats(d.lo - 1.0, d.hi + 1.0) | st.integers(int(d.lo) - 1, int(d.hi) + 1)
        if d is not None
        else st.nothing()
    )
    huge = st.integers(10**308, 10**400) | st.sampled_from([math.inf, -math.inf, math.nan])
    return name, draw(near | huge | JSON)


def _valid(d: Any, value: Any) -> bool:
    if isinstance(value, bool):
        value = int(value)
    if not isinstance(value, (int, float)) or abs(value) > 1e300 or not math.isfinite(value):
        return False
    return d.lo <= value <= d.hi and (not d.integer or value == int(value))


def _in_range(store: ParameterStore) -> None:
    for d in PARAMETERS:
        v = store.get(d.name)
        assert math.isfinite(v) and d.lo <= v <= d.hi, d.name
        assert not d.integer or v == int(v), d.name


@settings(max_examples=300, deadline=None)
@given(data=st.lists(entries(), max_size=12).map(dict))
def test_any_decoded_file_loads_in_range_and_takes_every_valid_value(data: dict[str, Any]) -> None:
    store = _store()
    ignored = store.load(data)  # never raises
    _in_range(store)
    by_name = {d.name: d for d in PARAMETERS}
    valid = {n: v for n, v in data.items() if n in by_name and _valid(by_name[n], v)}
    assert len(ignored) == len(data) - len(valid)
    assert all("\n" not in why for why in ignored)
    for name, value in valid.items():
        assert store.get(name) == float(value), name


@settings(max_examples=100, deadline=None)
@given(data=st.lists(entries(), max_size=8).map(dict))
def test_any_params_json_starts_the_store_in_range_with_one_line(
    tmp_path_factory: pytest.TempPathFactory, data: dict[str, Any]
) -> None:
    path = tmp_path_factory.mktemp("state") / "params.json"
    raw = json.dumps(data)  # inf and nan as Infinity and NaN: the reader refuses the file
    path.write_text(raw)
    store = _store(path=path)
    _in_range(store)
    assert len(store.warnings) <= 1 and all("\n" not in w for w in store.warnings)
    if store.warnings:  # something was unusable: the file as read is kept, the rest saved
        assert (path.parent / "params.json.corrupt").read_text() == raw
        assert "params.json" in store.warnings[0]
    if path.exists():  # what is there now reads back as the same values, silently
        again = _store(path=path)
        assert again.warnings == [] and again.values() == store.values()


def test_a_valid_file_round_trips_and_a_partly_bad_one_keeps_the_good_values(
    tmp_path: Path,
) -> None:
    path = tmp_path / "params.json"
    store = _store(path=path)
    assert store.set("SW_P_TH", 0.55) is None and store.set("NAV_DLL_ACT", 3) is None
    assert _store(path=path).values() == store.values()
    data = json.loads(path.read_text())
    data.update({"SW_P_TH": 99.0, "NO_SUCH": 1.0, "GF_ACTION": "x", "SW_HYST": 0.7})
    path.write_text(json.dumps(data))
    again = _store(path=path)
    assert (again.get("NAV_DLL_ACT"), again.get("SW_HYST"), again.get("SW_P_TH")) == (3, 0.7, 0.65)
    [line] = again.warnings
    assert line.startswith("params.json: 3 of") and "kept as params.json.corrupt" in line
    assert json.loads((tmp_path / "params.json.corrupt").read_text()) == data
    assert _store(path=path).values() == again.values()  # what was usable was saved


@pytest.mark.parametrize(("text", "why"), [("[" * 100_000 + "]" * 100_000, "nested deeper"),
                                           ('{"SW_P_TH": Infinity}', "Infinity"),
                                           ('{"SW_P_TH": 0.5', "Expecting"),
                                           ("[1, 2]", "not a JSON object")])  # fmt: skip
def test_a_corrupt_file_is_set_aside_and_the_defaults_used(tmp_path: Path, text: str,
                                                           why: str) -> None:  # fmt: skip
    path = tmp_path / "params.json"
    path.write_text(text)
    store = _store(path=path)
    [line] = store.warnings
    assert why in line and "params.json.corrupt" in line and "defaults used" in line
    assert (tmp_path / "params.json.corrupt").read_text() == text and not path.exists()
    assert store.values() == _store().values()


def test_the_readme_states_the_true_count_and_the_generated_list() -> None:
    from click.testing import CliRunner

    from autopilot.cli import cli

    readme = (Path(__file__).resolve().parent.parent / "README.md").read_text()
    counts = [int(n) for n in re.findall(r"(\d+)\s+parameters\b", readme)]
    assert counts and set(counts) == {len(PARAMETERS)}, counts
    listed = CliRunner().invoke(cli, ["presets", "--params"])
    assert listed.exit_code == 0 and listed.output.startswith("preset paper: ")
    assert f"```text\n{listed.output}```" in readme  # as `autopilot presets --params` prints it


# -- autopilot serve, alone, over UDP ------------------------------------------------
class Served:
    """``autopilot serve --fly none`` with a state directory, and a pymavlink GCS on it."""

    def __init__(self, state_dir: Path, gcs_port: int, sim_port: int) -> None:
        self.gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "autopilot.cli", "serve", "--fly", "none",
             "--sim", f"udpout:127.0.0.1:{sim_port}", "--gcs", f"udpout:127.0.0.1:{gcs_port}",
             "--state-dir", str(state_dir)],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        )  # fmt: skip

    def up(self) -> bool:
        return self.gcs.wait_heartbeat(timeout=90) is not None

    def read(self, name: str) -> Any:
        for _ in range(5):  # as clients do: ask again if the request or answer is lost
            self.gcs.mav.param_request_read_send(1, 1, name.encode(), -1)
            m = self.recv("PARAM_VALUE", lambda m: m.param_id == name)
            if m is not None:
                return m
        return None

    def recv(self, kind: str, cond: Any, timeout: float = 5.0) -> Any:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = self.gcs.recv_match(type=kind, blocking=True, timeout=0.5)
            if m is not None and cond(m):
                return m
        return None

    def stop(self) -> str:
        self.proc.terminate()
        try:
            out, _ = self.proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate(timeout=20)
        self.gcs.close()
        return out


@pytest.fixture(scope="module")
def deep_state(tmp_path_factory: pytest.TempPathFactory, free_udp_port: Any) -> Iterator[
    tuple[Served, Path]
]:  # fmt: skip
    state = tmp_path_factory.mktemp("state")
    (state / "params.json").write_text("[" * 100_000 + "]" * 100_000)
    served = Served(state, free_udp_port(), free_udp_port())
    try:
        assert served.up(), served.stop()
        yield served, state
    finally:
        if served.proc.poll() is None:
            served.stop()


def test_serve_starts_on_defaults_beside_a_deeply_nested_params_json(
    deep_state: tuple[Served, Path],
) -> None:
    served, state = deep_state
    m = served.read("SW_P_TH")
    assert m is not None and m.param_value == pytest.approx(0.65)  # the default
    assert (state / "params.json.corrupt").stat().st_size == 200_000
    assert served.proc.poll() is None


def test_param_set_of_the_wrong_type_is_refused_with_the_value_and_a_reason(
    deep_state: tuple[Served, Path],
) -> None:
    served, _ = deep_state
    cases = [("SW_P_TH", _raw(1), INT32, 0.65, "SW_P_TH is REAL32, sent as INT32"),
             ("SW_NW", 25.0, REAL32, 20, "SW_NW is INT32, sent as REAL32")]  # fmt: skip
    for name, raw, ptype, kept, why in cases:
        served.gcs.mav.param_set_send(1, 1, name.encode(), raw, ptype)
        m = served.recv("PARAM_VALUE", lambda m, n=name: m.param_id == n)
        assert m is not None, name
        value = m.param_value if m.param_type == REAL32 else struct.unpack(
            "<i", struct.pack("<f", m.param_value))[0]  # fmt: skip
        assert value == pytest.approx(kept) and m.param_type != ptype, name
        said = served.recv("STATUSTEXT", lambda m, w=why: w in m.text)
        assert said is not None and said.severity == M.MAV_SEVERITY_WARNING, name
    # the right type is taken, and kept in the state directory
    served.gcs.mav.param_set_send(1, 1, b"SW_NW", _raw(30), INT32)
    m = served.recv("PARAM_VALUE", lambda m: m.param_id == "SW_NW")
    assert m is not None and struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 30


def test_serve_starts_on_defaults_beside_an_infinite_params_json(
    tmp_path: Path, free_udp_port: Any
) -> None:
    (tmp_path / "params.json").write_text('{"SW_P_TH": Infinity, "SW_NW": 30}')
    served = Served(tmp_path, free_udp_port(), free_udp_port())
    try:
        assert served.up()
        m = served.read("SW_NW")
        assert m is not None and struct.unpack("<i", struct.pack("<f", m.param_value))[0] == 20
    finally:
        out = served.stop()
    assert "Traceback" not in out
    said = [line for line in out.splitlines() if "params.json" in line]
    assert len(said) == 1 and "Infinity" in said[0] and "params.json.corrupt" in said[0], out
    assert (tmp_path / "params.json.corrupt").exists()


def test_serve_said_it_once(deep_state: tuple[Served, Path]) -> None:
    served, _ = deep_state
    out = served.stop()
    assert "Traceback" not in out
    said = [line for line in out.splitlines() if "params.json" in line]
    assert len(said) == 1 and "nested deeper" in said[0], out


def test_replay_reads_the_logged_thresholds_by_their_declared_names_and_types() -> None:
    from gcs.flightlog import FlightRecord
    from gcs.replay import logged_params, supervisor_param_names

    assert supervisor_param_names()["SW_P_TH"] == "p_th"
    assert set(supervisor_param_names().values()) <= {
        f.name for f in dataclasses.fields(get_preset("paper").supervisor)
    }
    record = FlightRecord()
    record.params = {"SW_P_TH": (0.5, REAL32), "SW_PSI_HIGH": (_raw(1), INT32),
                     "SW_VARIANT": (_raw(3), INT32)}  # fmt: skip
    prm, variant, from_log = logged_params(record)
    assert from_log and prm.p_th == 0.5 and variant is Variant.EULER
    assert prm.psi_high == get_preset("paper").supervisor.psi_high  # of the wrong type: ignored
    record.params = {"SW_VARIANT": (3.0, REAL32)}
    assert logged_params(record)[1:] == (Variant.DUAL, False)
