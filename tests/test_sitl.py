"""SITL: the vehicle and the autopilot as two processes over UDP MAVLink, lockstep.

Everything stays on 127.0.0.1 with ephemeral ports; every process a test
starts is stopped by it (the Sitl context manager).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from autopilot.supervisor import Variant
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import get_preset
from sim.run import fly

TS = 0.01


def _config(tmp: Path, tag: str, **kw: object) -> SitlConfig:
    cfg = SitlConfig(fly="T2", speed="max", gcs=[], sim_log=tmp / f"sim_{tag}.npz",
                     autopilot_log=tmp / f"ap_{tag}.npz")  # fmt: skip
    for k, v in kw.items():
        setattr(cfg, k, v)
    return cfg


def _fly(cfg: SitlConfig) -> Sitl:
    with Sitl(cfg) as sitl:
        assert sitl.wait("sim", timeout_s=240) == 0, sitl.text("sim")
        sitl.stop("autopilot")
    return sitl


@pytest.fixture(scope="module")
def t2_flights(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[Sitl]]:
    tmp = tmp_path_factory.mktemp("sitl")
    return tmp, [_fly(_config(tmp, tag)) for tag in ("a", "b")]


def _track(sim_log: Path, n: int) -> np.ndarray:
    """True states (n, 13) at flight steps 0..n-1 from the vehicle's log."""
    log = np.load(sim_log)["log"]
    t_arm = log[log[:, 18] > 0.5][0, 0]
    k = np.round((log[:, 0] - t_arm) / TS).astype(int)
    out = np.full((n, 13), np.nan)
    sel = (k >= 0) & (k < n)
    out[k[sel]] = log[sel, 1:14]
    return out


def test_lockstep_t2_tracks_the_reference(t2_flights: tuple[Path, list[Sitl]]) -> None:
    tmp, _ = t2_flights
    ref = fly("T2", Variant.DUAL, get_preset("paper"), 0, estimator="ekf", wire_codec=True)
    n = len(ref.log.t)
    track = _track(tmp / "sim_a.npz", n)
    assert not np.isnan(track).any()  # the whole reference was flown
    err = np.linalg.norm(track[:, 0:3] - ref.log.x_ref, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.2


def test_lockstep_equals_sim_run(t2_flights: tuple[Path, list[Sitl]]) -> None:
    # The in-process flight through the same MAVLink codec is bit-identical;
    # the plain in-process flight (no float32/degE7 quantisation) stays within 10 cm.
    tmp, _ = t2_flights
    paper = get_preset("paper")
    wired = fly("T2", Variant.DUAL, paper, 0, estimator="ekf", wire_codec=True)
    plain = fly("T2", Variant.DUAL, paper, 0, estimator="ekf")
    track = _track(tmp / "sim_a.npz", len(wired.log.t))
    assert np.array_equal(track, wired.log.state)
    assert np.abs(track[:, 0:3] - plain.log.x).max() < 0.10
    assert abs(wired.rmse_m - plain.rmse_m) < 0.05


def test_two_runs_same_seed_byte_identical(t2_flights: tuple[Path, list[Sitl]]) -> None:
    tmp, _ = t2_flights
    for name in ("sim", "ap"):
        a = np.load(tmp / f"{name}_a.npz")["log"]
        b = np.load(tmp / f"{name}_b.npz")["log"]
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), name


def test_killed_autopilot_vehicle_waits_then_gives_up(tmp_path: Path) -> None:
    # lockstep waits for a silent autopilot (no simulated time passes), resending the
    # step, and gives up only after --give-up wall seconds without any datagram
    # 3600 s of flight: the kill comes long before the end at any speed
    cfg = _config(tmp_path, "kill_ap", give_up_s=3.0, duration_s=3600.0)
    with Sitl(cfg) as sitl:
        assert sitl.wait_for("autopilot", "flying", timeout_s=30.0)
        for _ in sitl.lines(timeout_s=2.0):  # well into the flight by then
            pass
        sitl.kill("autopilot")
        code = sitl.wait("sim", timeout_s=60)
        out = sitl.text("sim")
    assert "done at" not in out  # killed mid-flight, not ended
    assert "no actuator reply for 1 s" in out and "lockstep waits for the autopilot" in out
    assert "no word from the autopilot for 3 s" in out and "giving up" in out
    assert code == 3


def test_killed_sim_autopilot_reports_sensor_loss(tmp_path: Path) -> None:
    cfg = _config(tmp_path, "kill_sim", duration_s=3600.0)
    with Sitl(cfg) as sitl:
        assert sitl.wait_for("autopilot", "flying", timeout_s=30.0)
        for _ in sitl.lines(timeout_s=2.0):
            pass
        sitl.kill("sim")
        seen = sitl.wait_for("autopilot", "sensor loss", timeout_s=20.0)
        assert sitl.procs["autopilot"].poll() is None  # still alive, waiting
    assert seen, sitl.text("autopilot")


def test_gcs_sitl_runs_and_streams_switch_events(tmp_path: Path) -> None:
    import subprocess
    import sys

    from pymavlink import mavutil

    tlog = tmp_path / "sitl.tlog"
    out = subprocess.run(
        [sys.executable, "-m", "gcs.cli", "sitl", "--fly", "T1F", "--speed", "max",
         "--sim-port", "0", "--duration", "9", "--tlog", str(tlog)],
        capture_output=True, text=True, timeout=240,
    )  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    assert "udpin://0.0.0.0:14540" in out.stdout and "14550" in out.stdout
    assert "switch P=" in out.stdout  # the T1F turn switches to the geometric law
    assert "sim: done" in out.stdout
    # the tlog gcs sitl records by default holds the same switch event
    log = mavutil.mavlogfile(str(tlog))
    texts = []
    while (m := log.recv_match(type="STATUSTEXT")) is not None:
        texts.append(m.text)
    assert any(t.startswith("switch ") for t in texts), texts
