"""gcs param / arm / disarm / mode / watch / log record, run as a user runs them, on one SITL.

The SITL (vehicle on the ground, waiting for a ground station) sends to three
ports: one for the commands, one for a `gcs watch` running beside them, one
for a `gcs log record` running beside them. Each command is a subprocess.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil

from autopilot.parameters import ParameterStore
from autopilot.supervisor import Variant
from gcs.params import REAL32, Param, ParamFileError, format_value, plan_load, read_file
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import get_preset

GCS = [sys.executable, "-m", "gcs.cli"]
#: what the SITL's autopilot starts with (SitlConfig's preset; the store's default rule)
STORE = ParameterStore(get_preset(SitlConfig().preset), Variant.DUAL)


def _gcs(*args: str, timeout: float = 60) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=timeout)


def _start(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*GCS, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)  # fmt: skip


def _link(port: int) -> list[str]:
    return ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "20"]


@pytest.fixture(scope="module")
def ports(free_udp_port: Callable[[], int]) -> Iterator[dict[str, int]]:
    """Ports the SITL sends to: 'cmd' for the commands, 'watch' and 'log' beside them."""
    ports = {"cmd": free_udp_port(), "watch": free_udp_port(), "log": free_udp_port()}
    cfg = SitlConfig(fly="none", speed="1", duration_s=600.0,
                     gcs=[f"udpout:127.0.0.1:{p}" for p in ports.values()])  # fmt: skip
    with Sitl(cfg):
        yield ports


def test_param_list_is_complete_and_watch_stops_after_its_duration(
    ports: dict[str, int],
) -> None:
    watcher = _start("watch", "--duration", "2.5", *_link(ports["watch"]))  # meanwhile
    out = _gcs("param", "list", *_link(ports["cmd"]))
    assert out.returncode == 0, out.stderr
    names = [line.split()[0] for line in out.stdout.splitlines()]
    assert len(names) == STORE.count and len(set(names)) == STORE.count
    assert names == [d.name for d in STORE.defs]  # index order, each once

    watched, errors = watcher.communicate(timeout=60)
    assert watcher.returncode == 0, errors
    lines = watched.splitlines()  # not a terminal: plain lines
    assert any(re.fullmatch(r"mode [A-Z]+", line) for line in lines), lines  # the HEARTBEAT's
    assert any(line.startswith("mode ") and " Psi " in line for line in lines), lines  # status


def test_param_set_get_refuse_save_load(ports: dict[str, int], tmp_path: Path) -> None:
    link = _link(ports["cmd"])
    name = "SW_P_TH"
    lo, hi = STORE.limits(name)
    original = STORE.get(name)
    saved = tmp_path / "vehicle.params"
    assert _gcs("param", "save", str(saved), *link).returncode == 0
    new = format_value((original + lo) / 2, REAL32)  # in range, not the current value

    out = _gcs("param", "set", name, new, *link)
    assert out.returncode == 0, out.stderr
    got = _gcs("param", "get", name, *link)
    assert got.returncode == 0 and got.stdout.split() == [name, new]

    refused = _gcs("param", "set", name, format_value(hi + 1.0, REAL32), *link)
    assert refused.returncode == 1 and "refused" in refused.stderr
    assert f"kept {new}" in refused.stderr and "Traceback" not in refused.stderr

    loaded = _gcs("param", "load", str(saved), *link)  # a set confirmed by the vehicle's answer
    assert loaded.returncode == 0, loaded.stderr
    assert f"{name} {new} -> {format_value(original, REAL32)}" in loaded.stdout
    assert f"1 set, {STORE.count - 1} unchanged, 0 refused" in loaded.stdout


def test_unknown_parameter_is_a_usage_error(ports: dict[str, int]) -> None:
    out = _gcs("param", "get", "SW_P_TX", *_link(ports["cmd"]))
    assert out.returncode == 2 and "no parameter 'SW_P_TX'" in out.stderr
    assert "SW_P_TH" in out.stderr  # the close match is suggested


def test_param_files_qgc_and_mavproxy(tmp_path: Path) -> None:
    path = tmp_path / "mixed.params"
    path.write_text(f"# QGC\n1\t1\tSW_P_TH\t0.5\t{REAL32}\nSW_NW 30  # MAVProxy style\n")
    entries = read_file(path)
    assert [(n, v, t) for n, v, t, _ in entries] == [
        ("SW_P_TH", 0.5, REAL32),
        ("SW_NW", 30.0, None),
    ]
    int32 = mavutil.mavlink.MAV_PARAM_TYPE_INT32
    vehicle = [Param("SW_P_TH", 0.65, REAL32, 0, 2), Param("SW_NW", 20.0, int32, 1, 2)]
    assert [(p.name, v) for p, v in plan_load(path, entries, vehicle)] == [
        ("SW_P_TH", 0.5), ("SW_NW", 30.0)]  # fmt: skip
    path.write_text("SW_P_TH 0.5\nNO_SUCH 1\n")
    with pytest.raises(ParamFileError, match=r"mixed.params:2: .*'NO_SUCH'; nothing was sent"):
        plan_load(path, read_file(path), vehicle)
    path.write_text("SW_P_TH 0.5 7\n")
    with pytest.raises(ParamFileError, match=r"mixed.params:1: expected"):
        read_file(path)


def _arm_when_ready(link: list[str], timeout_s: float = 60.0) -> subprocess.CompletedProcess[str]:
    """gcs arm, again while the vehicle says its estimator is not aligned yet."""
    end = time.monotonic() + timeout_s
    while True:
        out = _gcs("arm", *link)
        if out.returncode == 0 or "not aligned" not in out.stderr or time.monotonic() > end:
            return out


class _Lines:
    """A process's stdout lines as they come (read in a thread)."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.lines: list[str] = []
        self._proc = proc
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        assert self._proc.stdout is not None
        for line in self._proc.stdout:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, wanted: list[str], timeout_s: float) -> list[str]:
        """Wait until every line of ``wanted`` has been printed; the ones still missing."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end and not set(wanted) <= set(self.lines):
            time.sleep(0.1)
        return [w for w in wanted if w not in self.lines]


def test_arm_disarm_mode_seen_by_watch_and_log(ports: dict[str, int], tmp_path: Path) -> None:
    link = _link(ports["cmd"])
    tlog = tmp_path / "beside.tlog"
    watcher = _start("watch", "--plain", "--duration", "300", *_link(ports["watch"]))
    watched = _Lines(watcher)
    recorder = _start("log", "record", str(tlog), "--duration", "3", *_link(ports["log"]))
    try:
        armed = _arm_when_ready(link)
        assert armed.returncode == 0 and "arm: accepted; armed" in armed.stdout, armed.stderr
        disarmed = _gcs("disarm", *link)
        assert disarmed.returncode == 0 and "disarmed" in disarmed.stdout, disarmed.stderr
        assert _gcs("arm", *link).returncode == 0
        out = _gcs("mode", "takeoff", *link)
        assert out.returncode == 0, out.stderr
        assert "mode TAKEOFF: accepted" in out.stdout
        assert out.stdout.strip().endswith("mode TAKEOFF")  # as the HEARTBEAT showed it
        # the watcher saw the same: the STATUSTEXTs and the HEARTBEAT's changes
        missing = watched.wait_for(["armed", "disarmed", "vehicle: mode takeoff", "mode TAKEOFF"],
                                   timeout_s=30)  # fmt: skip
    finally:
        watcher.send_signal(signal.SIGINT)  # Ctrl-C
        _, errors = watcher.communicate(timeout=30)
        recorder.communicate(timeout=60)
    assert not missing, watched.lines
    assert watcher.returncode == 0, errors
    assert any(" law " in line and " Psi " in line for line in watched.lines)
    assert recorder.returncode == 0
    log = mavutil.mavlogfile(str(tlog))
    kinds = set()
    while (m := log.recv_match()) is not None:
        kinds.add(m.get_type())
    assert {"HEARTBEAT", "NAMED_VALUE_FLOAT", "GLOBAL_POSITION_INT"} <= kinds


def test_errors_without_a_vehicle(udp_port: int) -> None:
    unknown = _start("mode", "cruise")
    silent = _gcs("param", "list", "--connect", f"udpin:127.0.0.1:{udp_port}", "--timeout", "1")
    assert silent.returncode == 1 and "no vehicle heartbeat" in silent.stderr
    assert len(silent.stderr.strip().splitlines()) == 1 and silent.stdout == ""
    _, err = unknown.communicate(timeout=60)
    assert unknown.returncode == 2 and "'cruise' is not one of" in err
