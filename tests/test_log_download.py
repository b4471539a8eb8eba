"""Log download from the SITL with real clients: gcs log, MAVSDK LogFiles, MAVProxy.

One SITL (on the ground, 4x real time) with a state directory is shared by the
module: two armings make two logs, each client lists and downloads them and the
bytes are compared with the files on disk; MAVProxy's ``log erase`` empties the
list; the last test arms and stops the autopilot with SIGTERM, and the log of
that arming is on disk, whole.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

import pytest
from test_mavproxy import MAVPROXY, _Console

from gcs import commands
from gcs.cli import main as gcs_main
from gcs.link import connect
from gcs.replay import read_tlog
from gcs.sitl import Sitl, SitlConfig

ARMED_S = 1.5  # wall seconds each arming lasts (6 s of sim time at 4x)


@dataclass
class Vehicle:
    sitl: Sitl
    state: Path
    ports: dict[str, int]

    def logs(self) -> list[Path]:
        return sorted((self.state / "log").glob("*.tlog"))


def _arm_and_disarm(port: int) -> None:
    conn = connect(f"udpin:127.0.0.1:{port}", 60.0)
    try:
        end = time.monotonic() + 60.0
        while not commands.arm(conn, 10.0).ok:  # refused until the estimator has aligned
            assert time.monotonic() < end, "never armable"
            time.sleep(0.5)
        time.sleep(ARMED_S)
        assert commands.disarm(conn, False, 10.0).ok
    finally:
        conn.close()


@pytest.fixture(scope="module")
def vehicle(tmp_path_factory: pytest.TempPathFactory,
            free_udp_port: Callable[[], int]) -> Iterator[Vehicle]:  # fmt: skip
    state = tmp_path_factory.mktemp("state")
    ports = {name: free_udp_port() for name in ("gcs", "mavsdk", "mavproxy")}
    cfg = SitlConfig(fly="none", speed="4", state_dir=state,
                     gcs=[f"udpout:127.0.0.1:{p}" for p in ports.values()])  # fmt: skip
    with Sitl(cfg) as sitl:
        for _ in range(2):
            _arm_and_disarm(ports["gcs"])
        v = Vehicle(sitl, state, ports)
        assert len(v.logs()) == 2
        yield v


def _gcs(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "gcs.cli", *args], capture_output=True,
                          text=True, timeout=120, cwd=cwd)  # fmt: skip


def test_gcs_log_list_and_download_and_replay(
    vehicle: Vehicle, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    link = ["--connect", f"udpin:127.0.0.1:{vehicle.ports['gcs']}"]
    listed = _gcs("log", "list", *link)
    assert listed.returncode == 0, listed.stderr
    on_disk = vehicle.logs()
    rows = [line.split() for line in listed.stdout.splitlines()]
    assert [(int(r[0]), int(r[1])) for r in rows] == [
        (i, p.stat().st_size) for i, p in enumerate(on_disk)
    ]
    got = _gcs("log", "download", "--all", "-o", str(tmp_path / "dl"), *link)
    assert got.returncode == 0, got.stderr
    files = sorted((tmp_path / "dl").iterdir())
    assert [f.name.split("_")[1] for f in files] == ["0", "1"]
    assert [f.read_bytes() for f in files] == [p.read_bytes() for p in on_disk]
    assert not list((tmp_path / "dl").glob("*.part"))
    # gcs replay reads what it downloaded
    replay = _gcs("replay", str(files[1]), "--json")
    assert replay.returncode == 0, replay.stderr
    report = json.loads(replay.stdout)
    assert report["messages"] > 20
    # user mistakes: one line, exit 2, nothing overwritten (in process: no start-up to wait)
    capsys.readouterr()
    for args, says in [(["7"], "no log 7"), (["1", "--all"], "not both"),
                       (["-o", str(tmp_path / "dl")], "exists")]:  # fmt: skip
        code = gcs_main(["log", "download", *args, *link])
        err = capsys.readouterr().err
        assert code == 2, (args, err)
        assert says in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1, err
    assert [f.read_bytes() for f in files] == [p.read_bytes() for p in on_disk]


def test_mavsdk_log_files(vehicle: Vehicle, tmp_path: Path) -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.log_files import LogFiles, LogFilesResult

    sdk = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    sdk.add_any_connection(f"udpin://127.0.0.1:{vehicle.ports['mavsdk']}")
    system = sdk.first_autopilot(30.0)
    assert system is not None
    logs = LogFiles(system)
    entries = logs.get_entries()
    on_disk = vehicle.logs()
    assert [(e.id, e.size_bytes) for e in entries] == [
        (i, p.stat().st_size) for i, p in enumerate(on_disk)
    ]
    assert entries[0].date.startswith(time.strftime("%Y-", time.gmtime()))  # ISO 8601, UTC
    done = threading.Event()
    results: list[LogFilesResult] = []

    def on_progress(result: LogFilesResult, progress: object, _user: object) -> None:
        if result != LogFilesResult.NEXT:
            results.append(result)
            done.set()

    out = tmp_path / "mavsdk.tlog"
    logs.download_log_file_async(entries[1], str(out), on_progress)
    assert done.wait(60.0), "MAVSDK never finished the download"
    assert results == [LogFilesResult.SUCCESS]
    assert out.read_bytes() == on_disk[1].read_bytes()


def test_mavproxy_log_list_download_and_erase(vehicle: Vehicle, tmp_path: Path) -> None:
    if not Path(MAVPROXY).exists():
        pytest.skip("MAVProxy not installed")
    on_disk = vehicle.logs()
    mp = _Console(vehicle.ports["mavproxy"], tmp_path)
    try:
        mp.expect("Detected vehicle")
        mp.send("log list")
        for i, p in enumerate(on_disk):
            line = mp.expect(f"Log {i}  numLogs {len(on_disk)}")
            assert f"size {p.stat().st_size}" in line
        mp.send("log download 0 mp.tlog")
        mp.expect("Finished downloading mp.tlog", timeout=60)
        assert (tmp_path / "mp.tlog").read_bytes() == on_disk[0].read_bytes()
        mp.send("log erase")
        time.sleep(0.5)
        mp.send("log list")
        mp.expect("No logs")
    finally:
        mp.close()
    assert vehicle.logs() == []


def test_sigterm_while_armed_keeps_the_log(vehicle: Vehicle) -> None:
    conn = connect(f"udpin:127.0.0.1:{vehicle.ports['gcs']}", 30.0)
    try:
        assert commands.arm(conn, 10.0).ok
        time.sleep(ARMED_S)
    finally:
        conn.close()
    autopilot = vehicle.sitl.procs["autopilot"]
    autopilot.send_signal(signal.SIGTERM)
    assert autopilot.wait(timeout=30) == 0
    (log,) = vehicle.logs()
    record = read_tlog(log)  # whole records only: a torn one would fail its coverage check
    assert "SW_P_TH" in record.params and record.messages > 20
