"""Shared fixtures: presets and a matplotlib that never opens a window."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("MAVLINK20", "1")  # pymavlink speaks MAVLink 2 in every test
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from mavcontract.presets import Preset, get_preset  # noqa: E402


@pytest.fixture(params=["paper", "tuned"])
def preset(request: pytest.FixtureRequest) -> Preset:
    return get_preset(request.param)


@pytest.fixture
def paper() -> Preset:
    return get_preset("paper")


def _test_ports() -> range:
    """The ports this test process hands out: below the kernel's ephemeral range, and
    a share of them of its own under pytest-xdist.

    A port found free by binding port 0 is an ephemeral one, and a test that leaves
    it unbound for a moment (``gcs`` commands bind ``udpin:`` one after the other)
    lost it to some other socket's ephemeral pick once in CI ("Address already in
    use"). The kernel never picks a port below its ephemeral range on its own, and
    each xdist worker takes a disjoint slice, so no test's port is given twice. The
    slice also stays clear of the default ports a user's SITL binds (4560, 14540,
    14550: under ``low``)."""
    low = 20000
    try:
        ephemeral = int(Path("/proc/sys/net/ipv4/ip_local_port_range").read_text().split()[0])
    except (OSError, ValueError, IndexError):
        ephemeral = 32768  # Linux's default
    high = max(ephemeral, low + 1000)
    worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
    k = int(worker[2:]) if worker[2:].isdigit() else 0
    n = max(int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1") or 1), k + 1)
    size = (high - low) // n
    return range(low + k * size, low + (k + 1) * size)


_PORTS = _test_ports()
_next_port = [_PORTS.start + os.getpid() % len(_PORTS)]  # a different start each run


def _free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for a client to bind): the
    next one of this process's slice that binds (see :func:`_test_ports`)."""
    for _ in range(len(_PORTS)):
        port = _next_port[0]
        _next_port[0] = port + 1 if port + 1 < _PORTS.stop else _PORTS.start
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
            try:
                sock.bind(("127.0.0.1", port))
            except OSError:
                continue
            return port
    raise RuntimeError(f"no free UDP port in {_PORTS.start}-{_PORTS.stop - 1}")


@pytest.fixture
def udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for a client to bind)."""
    return _free_udp_port()


@pytest.fixture(scope="module")
def free_udp_port() -> Callable[[], int]:
    """For module-scoped fixtures: each call gives another free UDP port."""
    return _free_udp_port


@dataclass
class Flight:
    """One ``gcs fly --json`` run: its tlog, JSON summary and live (stderr) lines."""

    tlog: Path
    summary: dict[str, object]
    live: list[str]
    returncode: int
    output: str


@pytest.fixture(scope="session")
def t3_flight(tmp_path_factory: pytest.TempPathFactory) -> Flight:
    """T3 (gust: switch events) flown once by ``gcs fly`` on a SITL it starts and stops,
    shared by the gcs fly and gcs replay tests."""
    tlog = tmp_path_factory.mktemp("t3") / "t3.tlog"
    out = subprocess.run([sys.executable, "-m", "gcs.cli", "fly", "T3", "--tlog", str(tlog),
                          "--json"], capture_output=True, text=True, timeout=400)  # fmt: skip
    lines = out.stdout.strip().splitlines()
    summary = json.loads(lines[-1]) if out.returncode == 0 and lines else {}
    return Flight(tlog, summary, out.stderr.splitlines(), out.returncode,
                  out.stdout[-2000:] + out.stderr[-2000:])  # fmt: skip
