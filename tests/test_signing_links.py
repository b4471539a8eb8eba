"""Signing across the vehicle's ground-station links, as an attacker on one of them tries it
(real processes on 127.0.0.1):

- signed frames captured on one GCS port and replayed byte for byte onto the other are
  refused (one time-stamp store for every link, as the MAVLink 2 signing rules ask);
- an unsigned SETUP_SIGNING from a link other than --signing-setup-link installs nothing
  (the real ground station is not locked out, no key is kept); on the named link it works.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

from gcs.sitl import Sitl, SitlConfig  # noqa: E402
from mavcontract.signing import now_timestamp, read_key, write_key  # noqa: E402

M = mavutil.mavlink
GCS = [sys.executable, "-m", "gcs.cli"]


class RawGcs:
    """A ground station on a bare UDP socket: sends frames as given, parses what comes."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.vehicle: tuple[str, int] | None = None  # the vehicle endpoint sending to us

    def recv(self, timeout_s: float) -> list[Any]:
        out: list[Any] = []
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                data, self.vehicle = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            out += [m for m in self.parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
            if out:
                return out
        return out

    def wait(self, match: Callable[[Any], bool], timeout_s: float) -> Any:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for m in self.recv(end - time.monotonic()):
                if match(m):
                    return m
        return None

    def drain(self) -> None:
        """Forget what has arrived so far (so an answer awaited next is a new one)."""
        self.sock.setblocking(False)
        try:
            while True:
                self.sock.recvfrom(65535)
        except BlockingIOError:
            pass
        finally:
            self.sock.settimeout(0.2)

    def send(self, frame: bytes) -> None:
        if self.vehicle is None:
            assert self.wait(lambda m: m.get_type() == "HEARTBEAT", 120.0) is not None
        assert self.vehicle is not None
        self.sock.sendto(frame, self.vehicle)

    def close(self) -> None:
        self.sock.close()


def _signer(key: bytes, link_id: int = 5) -> Any:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id, mav.signing.timestamp = link_id, now_timestamp()
    return mav


def _armed(m: Any) -> bool:
    return bool(m.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


def _heartbeat(gcs: RawGcs) -> Any:
    return gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1, 5.0)


def _p_th(gcs: RawGcs, frame: bytes) -> float | None:
    """SW_P_TH in the vehicle's answer to ``frame`` (None: no answer within 2 s)."""
    gcs.drain()
    gcs.send(frame)
    m = gcs.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == "SW_P_TH", 2.0)
    return None if m is None else round(float(m.param_value), 4)


def _set(mav: Any, value: float) -> bytes:
    return bytes(M.MAVLink_param_set_message(1, 1, b"SW_P_TH", value, 9).pack(mav))


def _arm(mav: Any, arm: int) -> bytes:
    cmd = M.MAVLink_command_long_message(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, arm, 0, 0, 0,
                                         0, 0, 0)  # fmt: skip
    return bytes(cmd.pack(mav))


def _read(mav: Any) -> bytes:
    return bytes(M.MAVLink_param_request_read_message(1, 1, b"SW_P_TH", -1).pack(mav))


def test_frames_replayed_onto_the_other_gcs_port_are_refused(
    tmp_path: Path, free_udp_port: Callable[[], int]
) -> None:
    key = write_key(tmp_path / "vehicle.key")
    ports = [free_udp_port(), free_udp_port()]
    cfg = SitlConfig(fly="none", speed="1", duration_s=600.0,
                     gcs=[f"udpout:127.0.0.1:{p}" for p in ports],
                     autopilot_args=["--signing-key", str(tmp_path / "vehicle.key"),
                                     "--state-dir", str(tmp_path / "state")])  # fmt: skip
    owner, attacker = RawGcs(ports[0]), RawGcs(ports[1])
    try:
        with Sitl(cfg) as sitl:
            assert owner.wait(lambda m: m.get_type() == "HEARTBEAT", 120.0) is not None
            mav = _signer(key)  # now: a time stamp from before the vehicle started is stale
            # the owner, on port 1: SW_P_TH 0.6, then back; the attacker captures both frames
            set_06 = _set(mav, 0.6)
            assert _p_th(owner, set_06) == 0.6
            assert _p_th(owner, _set(mav, 0.65)) == 0.65
            # ... arms it (every try captured), then disarms it
            arms, hb = [], None
            end = time.monotonic() + 120.0
            while time.monotonic() < end and not (hb is not None and _armed(hb)):
                arms.append(_arm(mav, 1))
                owner.send(arms[-1])
                hb = owner.wait(lambda m: m.get_type() == "HEARTBEAT" and _armed(m), 1.0)
            assert hb is not None and _armed(hb), sitl.text("autopilot")
            owner.send(_arm(mav, 0))
            assert owner.wait(lambda m: m.get_type() == "HEARTBEAT" and not _armed(m), 5.0)

            # the attacker replays them byte for byte onto port 2
            assert _p_th(attacker, set_06) is None  # no answer
            for frame in arms:
                attacker.send(frame)
            time.sleep(1.0)
            attacker.drain()
            assert not any(_armed(_heartbeat(attacker)) for _ in range(3))  # not armed
            assert _p_th(owner, _read(mav)) == 0.65  # not changed

            # port 2 itself works: a fresh signed frame there is taken (the control)
            assert _p_th(attacker, _set(mav, 0.62)) == 0.62
            sitl.stop("autopilot")
            sitl.wait("autopilot", timeout_s=10)
            out = sitl.text("autopilot")
    finally:
        owner.close()
        attacker.close()
    assert "refused 1 replayed frame(s)" in out, out
    print(f"replayed onto port 2: a PARAM_SET and {len(arms)} ARM frame(s), all refused")
    assert "Traceback" not in out


def test_setup_signing_only_from_the_named_link(
    tmp_path: Path, free_udp_port: Callable[[], int]
) -> None:
    state = tmp_path / "state"
    ports = {"setup": free_udp_port(), "other": free_udp_port()}
    urls = {name: f"udpout:127.0.0.1:{p}" for name, p in ports.items()}
    cmd = [sys.executable, "-m", "autopilot.cli", "serve", "--fly", "none",
           "--sim", f"udpout:127.0.0.1:{free_udp_port()}", "--gcs", urls["setup"],
           "--gcs", urls["other"], "--state-dir", str(state),
           "--signing-setup-link", urls["setup"]]  # fmt: skip
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        # an attacker on the other link: an unsigned SETUP_SIGNING with a key of its own
        attacker = RawGcs(ports["other"])
        plain = M.MAVLink(None, srcSystem=255, srcComponent=190)
        try:
            setup = M.MAVLink_setup_signing_message(1, 1, list(os.urandom(32)), now_timestamp())
            attacker.send(bytes(setup.pack(plain)))
            refusal = attacker.wait(lambda m: m.get_type() == "STATUSTEXT"
                                    and "SETUP_SIGNING refused" in m.text, 5.0)  # fmt: skip
            assert refusal is not None
            # nothing installed: the link still takes unsigned requests, nothing kept
            attacker.send(bytes(M.MAVLink_param_request_read_message(1, 1, b"", 0).pack(plain)))
            assert attacker.wait(lambda m: m.get_type() == "PARAM_VALUE", 2.0) is not None
            assert not (state / "signing_key").exists()
        finally:
            attacker.close()
        write_key(tmp_path / "mine.key")
        # gcs signing setup on the other link fails, and says where to look
        link = ["--timeout", "60", "--connect"]
        elsewhere = subprocess.run([*GCS, "signing", "setup", str(tmp_path / "mine.key"), *link,
                                    f"udpin:127.0.0.1:{ports['other']}"],
                                   capture_output=True, text=True, timeout=120)  # fmt: skip
        assert elsewhere.returncode == 1 and "--signing-setup-link" in elsewhere.stderr
        assert not (state / "signing_key").exists()
        # ... and works on the named one: key installed and kept
        named = subprocess.run([*GCS, "signing", "setup", str(tmp_path / "mine.key"), *link,
                                f"udpin:127.0.0.1:{ports['setup']}"],
                               capture_output=True, text=True, timeout=120)  # fmt: skip
        assert named.returncode == 0, named.stdout + named.stderr
        assert read_key(state / "signing_key") == read_key(tmp_path / "mine.key")
        # a key holder changes it there (SETUP_SIGNING signed with the current key)
        write_key(tmp_path / "new.key")
        change = subprocess.run([*GCS, "signing", "setup", str(tmp_path / "new.key"),
                                 "--current-key", str(tmp_path / "mine.key"), *link,
                                 f"udpin:127.0.0.1:{ports['setup']}"],
                                capture_output=True, text=True, timeout=120)  # fmt: skip
        assert change.returncode == 0, change.stdout + change.stderr
        assert read_key(state / "signing_key") == read_key(tmp_path / "new.key")
    finally:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "Traceback" not in out + err, out + err
    # the attacker's and each of gcs's tries on the other link refused; installed, changed
    assert out.count("SETUP_SIGNING refused") >= 2 and out.count("signing on: key") == 2, out
