"""Bring your own law: loading by module:Class and entry point, the example flying T2,
either side of the switched pair replaced, and every kind of fault caught in flight."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import law_samples
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from autopilot.control.custom import LawChoice, LawSpecError, check_command, load_law_class
from autopilot.control.types import Command
from autopilot.supervisor import Law, Variant
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import Preset
from sim.run import ExitStatus, fly

ROOT = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
SIM = [sys.executable, "-m", "sim.cli"]
EXAMPLE = "examples.my_law:MyLaw"


def test_the_example_flies_t2_on_the_ekf(paper: Preset) -> None:
    r = fly("T2", LawChoice.parse(EXAMPLE), paper, seed=0, estimator="ekf")
    assert r.exit_status is ExitStatus.COMPLETE
    assert r.law == EXAMPLE and r.law_fault is None
    assert r.rmse_m < 0.3  # it tracks: the built-in laws give 0.08-0.12 m here
    assert r.max_thrust_n <= 80.0 + 1e-9


def test_sim_run_cli_flies_the_example_from_a_fresh_directory(tmp_path: Path) -> None:
    # the module is found in the current directory (as `uvicorn app:app` finds it)
    (tmp_path / "hover_law.py").write_text(
        (ROOT / "examples" / "my_law.py").read_text(), encoding="utf-8"
    )
    out = subprocess.run(
        [*SIM, "run", "T2", "--law", "hover_law:MyLaw", "--estimator", "truth", "--json"],
        cwd=tmp_path, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert s["law"] == "hover_law:MyLaw" and s["exit_status"] == "complete"
    assert s["law_fault"] is None and s["rmse_m"] < 0.3


def test_the_readmes_command_flies_the_example_from_the_checkout() -> None:
    """``sim run T2 --law examples.my_law:MyLaw``, as the README gives it (EKF on)."""
    out = subprocess.run([*SIM, "run", "T2", "--law", EXAMPLE, "--json"], cwd=ROOT,
                         capture_output=True, text=True, timeout=300, check=False)  # fmt: skip
    assert out.returncode == 0, out.stderr
    s = json.loads(out.stdout)
    assert (s["law"], s["estimator"], s["exit_status"]) == (EXAMPLE, "ekf", "complete")
    assert s["law_fault"] is None and s["rmse_m"] < 0.3


def test_either_side_of_the_switched_pair_is_replaced(paper: Preset) -> None:
    spec = "law_samples:CountingGeometric"
    law_samples.CountingGeometric.updates = 0
    choice = LawChoice.parse("switched", geometric_law=spec)
    r = fly("T1F", choice, paper, seed=0, estimator="truth")
    assert r.law == f"switched[geometric={spec}]"
    geometric_steps = int(r.log.law.sum())
    assert r.switches > 0 and geometric_steps > 0
    # every step the supervisor gave the geometric side ran the user's class
    assert law_samples.CountingGeometric.updates >= geometric_steps
    builtin = fly("T1F", Variant.DUAL, paper, seed=0, estimator="truth")
    assert r.rmse_m == pytest.approx(builtin.rmse_m, rel=1e-9)  # the same law, loaded


@pytest.mark.parametrize(
    ("cls", "why"),
    [
        ("Raises", "RuntimeError: my law broke"),
        ("ReturnsNan", "not finite"),
        ("WrongShape", "shape (2,)"),
        ("NotACommand", "returned float"),
        ("ResetRaises", "reset(): ValueError: cannot reset"),
    ],
)
def test_a_faulty_law_falls_back_to_euler_and_keeps_flying(
    paper: Preset, cls: str, why: str
) -> None:
    r = fly("T2", LawChoice.parse(f"law_samples:{cls}"), paper, seed=0, estimator="truth")
    fault = r.law_fault
    assert fault is not None and why in fault.reason
    expected_t = 0.0 if cls == "ResetRaises" else law_samples.FAULT_T
    assert fault.t == pytest.approx(expected_t, abs=0.011)
    assert fault.law is Law.EULER
    assert r.exit_status is ExitStatus.COMPLETE  # the whole of T2 was flown
    assert np.isfinite(r.log.rotor_n).all()
    err = np.linalg.norm(r.log.x - r.log.x_ref, axis=1)
    assert err[-100:].max() < 0.5  # Euler still tracking at the end
    assert [e.kind for e in r.events].count("law_fault") == 1
    assert "LAW FAULT" in _summary_text(r)


def _summary_text(r: object) -> str:
    from sim.cli import _format_summary

    return _format_summary(r)  # type: ignore[arg-type]


def test_a_faulty_geometric_side_falls_back_when_switched_to(paper: Preset) -> None:
    choice = LawChoice.parse("switched", geometric_law="law_samples:Raises")
    r = fly("T1F", choice, paper, seed=0, estimator="truth")
    first_switch = next(e.t for e in r.events if e.kind == "switch")
    fault = r.law_fault
    assert fault is not None and fault.t >= first_switch
    assert r.exit_status is ExitStatus.COMPLETE
    after = r.log.t > fault.t + 0.01
    assert not r.log.law[after].any()  # Euler alone from the fault on (no more switching)
    assert not [e for e in r.events if e.kind == "switch" and e.t > fault.t]


def test_entry_point_names_a_law(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # an installed distribution declaring the entry point (its metadata on sys.path)
    dist = tmp_path / "my_laws-1.0.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: my-laws\nVersion: 1.0\n")
    (dist / "entry_points.txt").write_text(
        "[dualswitch.laws]\ncounting = law_samples:CountingGeometric\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    assert load_law_class("counting") is law_samples.CountingGeometric
    with pytest.raises(LawSpecError, match="counting"):  # the message lists what is installed
        load_law_class("not_installed")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--law", "no_such_module:Law"], "cannot import 'no_such_module'"),
        (["--law", "law_samples:Missing"], "has no 'Missing'"),
        (["--law", "law_samples:NoUpdate"], "has no update()"),
        (["--law", "law_samples:BadInit"], "needs a licence file"),
        (["--law", "nonsense"], "is not a law"),
        (["--law", "law_samples:Raises", "--geometric-law", EXAMPLE], "flies that law alone"),
        (["--geometric-law", "law_samples:Missing"], "--geometric-law"),
    ],
)
def test_sim_run_law_mistakes_are_one_line_exit_2(args: list[str], message: str) -> None:
    out = subprocess.run([*SIM, "run", "T2", *args], cwd=HERE, capture_output=True, text=True,
                         timeout=120, check=False)  # fmt: skip
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_gcs_checks_the_form_only() -> None:
    gcs = [sys.executable, "-m", "gcs.cli"]
    bad = subprocess.run([*gcs, "sitl", "--law", "not a law!", "--no-tlog"], capture_output=True,
                         text=True, timeout=60, check=False)  # fmt: skip
    assert bad.returncode == 2 and "package.module:Class" in bad.stderr
    side = subprocess.run([*gcs, "fly", "T2", "--geometric-law", "switched"], capture_output=True,
                          text=True, timeout=60, check=False)  # fmt: skip
    assert side.returncode == 2  # a side takes a class, not a variant


def test_gcs_fly_flies_a_users_law_and_shows_its_fault_whole(tmp_path: Path) -> None:
    """``gcs fly --law module:Class``: the SITL it starts flies that law (it faults at
    1 s, so the vehicle's STATUSTEXT proves it ran), the Euler law finishes the
    mission, and the fault's long text reaches the user in one line."""
    out = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "fly", "T2", "--law", "law_samples:Raises", "--json",
         "--tlog", str(tmp_path / "t2.tlog")],
        cwd=HERE, capture_output=True, text=True, timeout=300, check=False,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1])["completed"]
    assert "law law_samples:Raises; flying T2" in out.stderr
    fault = [line for line in out.stderr.splitlines() if "law fault" in line]
    assert len(fault) == 1, out.stderr[-3000:]  # one line, not its 50-byte chunks
    assert fault[0].startswith("vehicle: law fault t=1.0")  # (the arm's sim time varies)
    assert fault[0].endswith("s, Euler law flies: law_samples:Raises update(): RuntimeError: "
                             "my law broke")  # fmt: skip


def test_gcs_passes_the_law_to_autopilot_serve() -> None:
    from gcs.sitlopts import SitlOptions

    def side_laws(euler: str | None, geometric: str | None) -> list[str]:
        opts = SitlOptions("switched", euler, geometric, "paper", "mems", None, 0, 1.0, None,
                           None, None)  # fmt: skip
        return list(opts.config()["autopilot_args"])

    assert side_laws("a.b:C", None) == ["--euler-law", "a.b:C"]
    assert side_laws(None, "x:Y") == ["--geometric-law", "x:Y"]


@given(
    st.one_of(
        st.tuples(
            st.one_of(st.floats(), st.integers(-5, 5), st.text(max_size=3), st.none()),
            st.one_of(
                st.lists(st.floats(), max_size=4),
                st.lists(st.lists(st.floats(), max_size=2), max_size=3),
                st.text(max_size=3),
            ),
            st.text(max_size=5),
        ),
        st.floats(),
        st.lists(st.floats(), max_size=4).map(tuple),
        st.none(),
    )
)
def test_check_command_accepts_only_finite_commands(cmd: object) -> None:
    try:
        out = check_command(cmd)
    except ValueError:
        return
    assert isinstance(out, Command)
    assert math.isfinite(out.thrust_n) and out.thrust_n >= 0.0
    assert out.moment_nm.shape == (3,) and np.isfinite(out.moment_nm).all()


def test_sitl_says_the_fault_and_keeps_flying(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pymavlink import mavutil

    monkeypatch.chdir(HERE)  # autopilot serve imports law_samples from its directory
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255)
    port = gcs.port.getsockname()[1]
    # 4x real time, not max: at max speed telemetry can overrun the test's UDP buffer
    cfg = SitlConfig(fly="T2", law="law_samples:Raises", speed="4", duration_s=8.0,
                     gcs=[f"udpout:127.0.0.1:{port}"],
                     autopilot_log=tmp_path / "ap.npz")  # fmt: skip
    texts: list[str] = []
    try:
        with Sitl(cfg) as sitl:
            end = time.monotonic() + 240
            while sitl.procs["sim"].poll() is None and time.monotonic() < end:
                m = gcs.recv_match(type="STATUSTEXT", blocking=True, timeout=0.2)
                if m is not None:
                    texts.append(m.text)
            assert sitl.wait("sim", timeout_s=10) == 0, sitl.text("sim")
            sitl.stop("autopilot")
            printed = sitl.text("autopilot")
    finally:
        gcs.close()
    assert any(t.startswith("law fault t=1.00s, Euler law flies") for t in texts), texts
    assert "law_fault" in printed and "my law broke" in printed, printed
    saved = np.load(tmp_path / "ap.npz")
    events = json.loads(str(saved["events"]))
    fault = next(e for e in events if e["kind"] == "law_fault")
    assert "RuntimeError: my law broke" in fault["reason"]
    log = saved["log"]
    assert log[-1, 0] > fault["t"] + 4.0  # still flying seconds later
    truth, ref = log[-1, 14:17], log[-1, 27:30]
    assert np.linalg.norm(truth - ref) < 0.5


def test_a_fault_is_said_once_by_the_next_step_output(paper: Preset) -> None:
    from autopilot.control.types import Reference, State
    from autopilot.controller import FlightController

    ctrl = FlightController(paper, Variant.EULER, {Law.EULER: "law_samples:ResetRaises"})
    ctrl.reset(0.0)  # the fault happens here, before any step
    state = State.of([0.0, 0.0, -5.0], [0.0] * 3, [0.0, 0.0, 0.0, 1.0], [0.0] * 3)
    ref = Reference.of([0.0, 0.0, -5.0])
    kinds = [[e.kind for e in ctrl.step(0.01 * k, state, ref).supervision.events]
             for k in range(3)]  # fmt: skip
    assert kinds == [["law_fault"], [], []]
    assert ctrl.step_fixed(0.05, state, ref, Law.GEOMETRIC).supervision.law is Law.EULER


@given(st.text(max_size=40))
def test_the_form_check_never_raises_and_accepts_module_class(text: str) -> None:
    from mavcontract import lawspec

    why = lawspec.form_error(text)
    assert why is None or (isinstance(why, str) and "is not a law" in why)
    if lawspec.SPEC.fullmatch(text) or text.lower() in lawspec.VARIANTS:
        assert why is None
    assert lawspec.form_error("a.b:C") is None and lawspec.form_error("switched") is None
    assert lawspec.form_error("switched", variant_allowed=False) is not None
