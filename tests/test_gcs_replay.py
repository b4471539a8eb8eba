"""gcs replay on the tlog of a real ``gcs fly T3`` (shared with test_gcs_fly), on a
MAVProxy-style MAVLink 1 tlog of another vehicle, and on bad input."""

from __future__ import annotations

import json
import os
import random
import struct
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import Flight
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink2

from gcs.cli import main
from gcs.flightlog import FlightRecord
from mavcontract.energy import hover_power_w
from mavcontract.presets import get_preset

GCS = [sys.executable, "-m", "gcs.cli"]


def _replay(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, "replay", *args], capture_output=True, text=True, timeout=120)


@pytest.fixture(scope="module")
def flight(t3_flight: Flight) -> Flight:
    assert t3_flight.returncode == 0, t3_flight.output
    return t3_flight


def test_replay_prints_the_live_events_and_the_summary(flight: Flight) -> None:
    out = _replay(str(flight.tlog))
    assert out.returncode == 0, out.stderr
    live = [line for line in flight.live if line.startswith("event: ")]
    assert live and [line for line in out.stdout.splitlines() if line.startswith("event: ")] == live
    assert f"items reached  {flight.summary['items_reached']}" in out.stdout
    assert f"switches       {flight.summary['switches']}" in out.stdout
    assert "not in log" not in out.stdout


def test_replay_json_matches_the_live_summary_and_plots(flight: Flight, tmp_path: Path) -> None:
    png = tmp_path / "replay.png"
    out = _replay(str(flight.tlog), "--json", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    live = flight.summary
    assert got["events"] == live["events"] and got["switches"] == live["switches"]
    assert got["items_reached"] == live["items_reached"]
    # the same code on the same messages: the same numbers as gcs fly printed
    assert got["rmse_m"] == live["rmse_m"] and got["energy_kj"] == live["energy_kj"]
    assert got["duration_s"] == live["duration_s"] and got["max_alt_m"] == live["max_alt_m"]
    veh = get_preset("paper").vehicle
    floor_kj = hover_power_w(veh.hover_thrust_n, veh.yaw_coeff_m, veh.k_f) * got["duration_s"] / 1e3
    assert 0.95 * floor_kj < got["energy_kj"] < 2.0 * floor_kj  # Eq. 43 over the flight
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 20_000


def test_what_if_same_thresholds_reproduce_the_events_and_high_p_th_never_switches(
    flight: Flight,
) -> None:
    p_th = get_preset("paper").supervisor.p_th
    same = _replay(str(flight.tlog), "--json", "--what-if", f"P_th={p_th}")
    assert same.returncode == 0, same.stderr
    w = json.loads(same.stdout)["what_if"]
    assert w["now"] == w["then"] == flight.summary["events"]
    high = _replay(str(flight.tlog), "--what-if", "SW_P_TH=5")  # the GCS name works too
    assert high.returncode == 0, high.stderr
    assert "reproduces the logged events: yes" in high.stdout
    assert f"switches: then {flight.summary['switches']}, now 0" in high.stdout


def _mavproxy_style_tlog(path: Path) -> None:
    """What MAVProxy writes: per message, big-endian microseconds then the frame (here
    MAVLink 1, from an ArduPilot-like vehicle with none of our streams)."""
    mav = mavlink1.MAVLink(None, srcSystem=7, srcComponent=1)
    msgs = [
        mav.heartbeat_encode(2, 3, 81, 0, 4),
        mav.statustext_encode(6, b"PreArm: all good"),
        mav.global_position_int_encode(1000, 473977420, 85455940, 500000, 12340, 0, 0, 0, 0),
        mav.attitude_encode(1000, 0.01, 0.02, 0.0, 0.0, 0.0, 0.0),
        mav.global_position_int_encode(2000, 473977420, 85455940, 501000, 13450, 0, 0, 0, 0),
    ]
    with path.open("wb") as f:
        for i, m in enumerate(msgs):
            f.write(struct.pack(">Q", 1_700_000_000_000_000 + i * 100_000) + m.pack(mav))


def test_a_mavproxy_tlog_replays_with_not_in_log(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    tlog = tmp_path / "other.tlog"
    _mavproxy_style_tlog(tlog)
    assert main(["replay", str(tlog)]) == 0
    text = capsys.readouterr().out
    assert "5 messages" in text and "no switch events in log" in text
    assert "max altitude   13.45 m" in text
    assert "RMSE           not in log" in text and "energy         not in log" in text
    assert main(["replay", str(tlog), "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert got["rmse_m"] is None and got["energy_kj"] is None and got["switches"] == 0
    assert main(["replay", str(tlog), "--what-if", "P_th=0.5"]) == 1
    assert "not in log" in capsys.readouterr().err


def test_rmse_pairs_position_and_reference_across_stream_phases() -> None:
    """Position 0.5 m off a straight reference (3-4-0 triangle), the two streams 50 ms
    apart: interpolating the reference to each position time gives exactly 0.5 m."""
    mav = mavlink2.MAVLink(None)
    record = FlightRecord()
    for base_mode in (0, 128):  # disarmed, then armed: the energy counts from this arming
        record.add(mav.heartbeat_encode(2, 12, base_mode, 0, 4))
    for k in range(50):
        t_ref, t_pos = 1000 + 100 * k, 1050 + 100 * k  # ms
        along = 2.0 * t_ref / 1000.0  # 2 m/s north
        record.add(mav.position_target_local_ned_encode(t_ref, 1, 0, along, 0.0, -5.0,
                                                        2.0, 0, 0, 0, 0, 0, 0, 0))  # fmt: skip
        on_ref = 2.0 * t_pos / 1000.0
        record.add(mav.local_position_ned_encode(t_pos, on_ref + 0.3, 0.4, -5.0, 2.0, 0, 0))
        record.add(mav.named_value_float_encode(t_ref, b"E_J", 100.0 * k))
    assert record.rmse_m() == pytest.approx(0.5, abs=1e-5)  # float32 on the wire
    assert record.energy_kj() == pytest.approx(4.9)
    assert record.duration_s() == pytest.approx(4.9)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["missing.tlog"], "no such file"),
        (["notes.txt"], "not a tlog"),
        (["empty.tlog"], "not a tlog"),
        (["random.tlog"], "not a tlog"),
        (["x.tlog", "--plot", "nodir/x.png"], "cannot write --plot"),
        (["x.tlog", "--what-if", "P_th"], "is not NAME=VALUE"),
        (["x.tlog", "--what-if", "P_th=high"], "is not a number"),
        (["x.tlog", "--what-if", "bogus=1"], "unknown parameter"),
        (["x.tlog", "--what-if", "P_th=9"], "out of range"),
        (["x.tlog", "--what-if", "SW_NW=5"], "changes the indices"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(
    args: list[str],
    message: str,
    tmp_path: Path,
    capsys,
    monkeypatch,  # noqa: ANN001
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "notes.txt").write_text("not a log\n" * 50)
    (tmp_path / "empty.tlog").write_bytes(b"")
    (tmp_path / "random.tlog").write_bytes(random.Random(6).randbytes(20_000))
    _mavproxy_style_tlog(tmp_path / "x.tlog")
    assert main(["replay", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_bad_input_in_a_process_exits_2_without_traceback(tmp_path: Path) -> None:
    out = _replay(str(tmp_path / "nope.tlog"))
    assert out.returncode == 2 and "no such file" in out.stderr and "Traceback" not in out.stderr


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads a file whatever its mode")
def test_an_unreadable_tlog_is_a_usage_error(tmp_path: Path, capsys) -> None:  # noqa: ANN001
    tlog = tmp_path / "locked.tlog"
    _mavproxy_style_tlog(tlog)
    tlog.chmod(0)
    assert main(["replay", str(tlog)]) == 2
    assert "cannot read" in capsys.readouterr().err
