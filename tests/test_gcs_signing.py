"""gcs commands against a vehicle that signs (MAVLink 2): with --signing-key they fly and
set parameters; without it, or with another key, they stop at once and say why."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import click
import pytest
from pymavlink import mavutil

from gcs.cli import cli
from gcs.link import connect
from gcs.sitl import Sitl, SitlConfig
from mavcontract.signing import now_timestamp, write_key

M = mavutil.mavlink

GCS = [sys.executable, "-m", "gcs.cli"]
#: every gcs command that talks to a vehicle
VEHICLE_COMMANDS = ["fly", "mission upload", "mission download", "mission clear", "param list",
                    "param get", "param set", "param save", "param load", "arm", "disarm",
                    "takeoff", "land", "rtl", "mode", "watch", "log record"]  # fmt: skip


def _gcs(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*GCS, *args], capture_output=True, text=True, timeout=timeout)


def test_every_vehicle_command_takes_a_signing_key() -> None:
    for name in VEHICLE_COMMANDS:
        cmd: click.Command = cli
        for word in name.split():
            cmd = cmd.commands[word]  # type: ignore[attr-defined]
        assert "--signing-key" in [o for p in cmd.params for o in p.opts], name


@pytest.fixture(scope="module")
def signing_sitl(
    tmp_path_factory: pytest.TempPathFactory, free_udp_port: Callable[[], int]
) -> Iterator[dict[str, object]]:
    """A SITL whose autopilot signs with a key of its own (--signing-key), on the ground."""
    keys = tmp_path_factory.mktemp("keys")
    write_key(keys / "vehicle.key")
    write_key(keys / "other.key", os.urandom(32))
    ports = {"fly": free_udp_port(), "cmd": free_udp_port()}
    cfg = SitlConfig(fly="none", speed="4",
                     gcs=[f"udpout:127.0.0.1:{p}" for p in ports.values()],
                     autopilot_args=["--signing-key", str(keys / "vehicle.key")])  # fmt: skip
    with Sitl(cfg):
        yield {"ports": ports, "keys": keys}


def _link(port: object) -> list[str]:
    return ["--connect", f"udpin:127.0.0.1:{port}", "--timeout", "60"]


def test_param_set_with_the_key_and_a_clear_error_without(
    signing_sitl: dict[str, object],
) -> None:
    link = _link(signing_sitl["ports"]["cmd"])  # type: ignore[index]
    keys: Path = signing_sitl["keys"]  # type: ignore[assignment]
    key = ["--signing-key", str(keys / "vehicle.key")]
    out = _gcs("param", "set", "SW_P_TH", "0.6", *link, *key)
    assert out.returncode == 0, out.stdout + out.stderr
    got = _gcs("param", "get", "SW_P_TH", *link, *key)
    assert got.returncode == 0 and got.stdout.split() == ["SW_P_TH", "0.6"], got.stderr

    plain = _gcs("param", "set", "SW_P_TH", "0.5", *link)
    assert plain.returncode == 1 and "signs its messages" in plain.stderr, plain.stderr
    assert "--signing-key" in plain.stderr and "Traceback" not in plain.stderr
    other = _gcs("arm", *link, "--signing-key", str(keys / "other.key"))
    assert other.returncode == 1 and "signs with another key" in other.stderr, other.stderr
    assert "Traceback" not in other.stderr
    again = _gcs("param", "get", "SW_P_TH", *link, *key)  # neither changed anything
    assert again.returncode == 0 and again.stdout.split() == ["SW_P_TH", "0.6"]
    bad = keys / "bad.key"
    bad.write_text("not a key\n")
    usage = _gcs("param", "get", "SW_P_TH", *link, "--signing-key", str(bad))
    assert usage.returncode == 2 and "not a signing key" in usage.stderr


def test_gcs_fly_a_signing_vehicle(signing_sitl: dict[str, object], tmp_path: Path) -> None:
    link = _link(signing_sitl["ports"]["fly"])  # type: ignore[index]
    keys: Path = signing_sitl["keys"]  # type: ignore[assignment]
    plain = _gcs("fly", "T1F", *link, "--tlog", str(tmp_path / "plain.tlog"))
    assert plain.returncode == 1 and "signs its messages" in plain.stderr, plain.stderr
    assert "mission" not in plain.stdout  # stopped before anything was sent

    out = _gcs("fly", "T1F", *link, "--signing-key", str(keys / "vehicle.key"), "--json",
               "--tlog", str(tmp_path / "signed.tlog"), timeout=400)  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    summary = json.loads(out.stdout.strip().splitlines()[-1])
    assert summary["completed"] and isinstance(summary["reached"], int) and summary["reached"] > 0


def test_gcs_fly_starts_a_signing_sitl_with_its_key(tmp_path: Path) -> None:
    """Without --connect, the SITL `gcs fly` starts signs with the key it was given (else
    the key's check of the first heartbeat stops the flight: 'does not sign')."""
    write_key(tmp_path / "vehicle.key")
    out = _gcs("fly", "T1F", "--speed", "4", "--signing-key", str(tmp_path / "vehicle.key"),
               "--json", "--tlog", str(tmp_path / "t1f.tlog"), timeout=600)  # fmt: skip
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    assert json.loads(out.stdout.strip().splitlines()[-1])["completed"]


def test_a_forged_frame_stamped_far_ahead_does_not_hide_the_vehicle(udp_port: int) -> None:
    """pymavlink alone records a stream's time stamp before checking the signature: one
    forged frame stamped 2^48-1 would make it drop every real frame after it."""
    key = os.urandom(32)
    vehicle = M.MAVLink(None, srcSystem=1, srcComponent=1)
    vehicle.signing.secret_key, vehicle.signing.sign_outgoing = key, True
    vehicle.signing.timestamp = now_timestamp()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    to = ("127.0.0.1", udp_port)
    beating = threading.Event()

    def beat() -> None:
        while not beating.wait(0.05):
            sock.sendto(_heartbeat(vehicle), to)

    thread = threading.Thread(target=beat, daemon=True)
    thread.start()
    conn = None
    try:
        conn = connect(f"udpin:127.0.0.1:{udp_port}", 10.0, key=key)
        forged = bytearray(_heartbeat(vehicle))
        forged[-12:-6] = (2**48 - 1).to_bytes(6, "little")  # far ahead; signature now wrong
        sock.sendto(bytes(forged), to)
        time.sleep(0.2)
        conn.recv_match(blocking=False)  # the forged frame is read (and refused)
        hb = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=2.0)
        assert hb is not None and hb.get_signed()  # the vehicle is still heard
    finally:
        beating.set()
        thread.join(timeout=2)
        sock.close()
        if conn is not None:
            conn.close()


def _heartbeat(mav: Any) -> bytes:
    msg = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, 3, 3)
    return bytes(msg.pack(mav))
