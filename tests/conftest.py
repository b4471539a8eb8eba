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


def _free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that was free a moment ago (for a client to bind)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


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
