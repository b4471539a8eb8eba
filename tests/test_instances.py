"""SITL instances (PX4's ``-i N``): two flights side by side, each its own system id;
a port someone else holds fails at once, in one line, exit 2. Ports are test-chosen
free ones (never 4560, 14540 or 14550)."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from pymavlink import mavutil
from sitl_procs import GCS, Command

from mavcontract import instances
from mavcontract.udp import Endpoint, PortInUse, free_port

SIM = [sys.executable, "-m", "sim.cli"]


@pytest.fixture
def held_port() -> Iterator[int]:
    """A UDP port on 127.0.0.1 another process holds (bound, as a running vehicle does)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        yield int(sock.getsockname()[1])


def test_instance_numbering_is_px4s() -> None:
    assert [instances.sim_port(n) for n in (0, 1, 9)] == [4560, 4561, 4569]
    assert [instances.api_port(n) for n in (0, 1, 9)] == [14540, 14541, 14549]
    assert [instances.system_id(n) for n in (0, 1)] == [1, 2] and instances.GCS_PORT == 14550
    with pytest.raises(ValueError):
        instances.sim_port(10)


def test_a_bound_port_is_ours_alone(held_port: int) -> None:
    with pytest.raises(PortInUse) as err:
        Endpoint(f"udpin:127.0.0.1:{held_port}", 1, 51)
    text = str(err.value)
    assert str(held_port) in text and "--instance" in text and "\n" not in text


def _tlog_system_ids(path: Path) -> set[int]:
    log = mavutil.mavlogfile(str(path))
    ids = set()
    while (m := log.recv_match(type="HEARTBEAT")) is not None:
        if m.get_srcComponent() == 1:
            ids.add(m.get_srcSystem())
    return ids


def test_two_gcs_fly_at_once_both_complete_as_their_own_system(tmp_path: Path) -> None:
    runs = []
    for n in (0, 1):
        ports = ["--sim-port", str(free_port()), "--api-port", str(free_port())]
        runs.append(Command([*GCS, "fly", "T1", "--instance", str(n), *ports, "--json",
                             "--tlog", str(tmp_path / f"i{n}.tlog")]))  # fmt: skip
    try:
        codes = [run.wait(timeout_s=400) for run in runs]
    finally:
        for run in runs:
            run.stop()
    for n, (run, code) in enumerate(zip(runs, codes, strict=True)):
        assert code == 0, run.output[-3000:]
        assert json.loads(run.lines[-1])["completed"]
        assert f"instance {n}, system id {n + 1}" in run.output
        assert _tlog_system_ids(tmp_path / f"i{n}.tlog") == {n + 1}


@pytest.mark.parametrize("command", [
    [*SIM, "serve", "--connect", "udpin:127.0.0.1:{port}"],
    [*GCS, "fly", "T1", "--sim-port", "{port}"],
    [*GCS, "fly", "T1", "--api-port", "{port}"],
    [*GCS, "sitl", "--sim-port", "{port}", "--no-tlog"],
])  # fmt: skip
def test_a_second_vehicle_on_a_bound_port_fails_at_once(command: list[str], held_port: int) -> None:
    args = [a.format(port=held_port) for a in command]
    out = subprocess.run(args, capture_output=True, text=True, timeout=120)
    assert out.returncode == 2, out.stdout + out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and str(held_port) in lines[0] and "--instance" in lines[0], lines
    assert "Traceback" not in out.stderr
