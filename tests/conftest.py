"""Shared fixtures: presets and a matplotlib that never opens a window."""

from __future__ import annotations

import os
import socket
from collections.abc import Callable

os.environ.setdefault("MAVLINK20", "1")  # pymavlink speaks MAVLink 2 in every test
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from autopilot.params import Preset, get_preset  # noqa: E402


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
