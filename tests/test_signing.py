"""MAVLink 2 signing end to end: gcs signing keygen/setup, then clients that sign, do not,
use another key, replay, come late, or speak MAVLink 1 (real processes on 127.0.0.1)."""

from __future__ import annotations

import os
import socket
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from click.testing import CliRunner  # noqa: E402
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from autopilot.cli import main as autopilot_main  # noqa: E402
from autopilot.link.vehicle_signing import (  # noqa: E402
    MAX_TIMESTAMP,
    VehicleSigning,
    read_timestamp,
)
from gcs.cli import cli as gcs_cli  # noqa: E402
from gcs.sitl import Sitl, SitlConfig  # noqa: E402
from mavcontract.signing import (  # noqa: E402
    TICKS_PER_S,
    SigningError,
    now_timestamp,
    read_key,
    write_key,
)

M = mavutil.mavlink


def _param_request(mav: Any, index: int, mavlink1: bool = False) -> bytes:
    msg = M.MAVLink_param_request_read_message(1, 1, b"", index)
    return bytes(msg.pack(mav, force_mavlink1=mavlink1))


def _answered(sock: socket.socket, to: tuple[str, int], frame: bytes, index: int) -> bool:
    """Send ``frame`` (a PARAM_REQUEST_READ of ``index``); its PARAM_VALUE within 0.6 s?"""
    parser = M.MAVLink(None)
    parser.robust_parsing = True
    sock.sendto(frame, to)
    end = time.monotonic() + 0.6
    while time.monotonic() < end:
        try:
            data = sock.recvfrom(65535)[0]
        except TimeoutError:
            continue
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "PARAM_VALUE" and m.param_index == index:
                return True
    return False


def _signer(key: bytes, link_id: int, timestamp: int | None = None) -> Any:
    mav = M.MAVLink(None, srcSystem=255, srcComponent=191)
    mav.signing.secret_key, mav.signing.sign_outgoing = key, True
    mav.signing.link_id = link_id
    mav.signing.timestamp = timestamp if timestamp is not None else now_timestamp()
    return mav


def test_signing_setup_then_only_signed_fresh_frames_are_answered(
    tmp_path: Path, udp_port: int
) -> None:
    key_file, state = tmp_path / "vehicle.key", tmp_path / "state"
    made = CliRunner().invoke(gcs_cli, ["signing", "keygen", str(key_file)])
    assert made.exit_code == 0, made.output
    key = read_key(key_file)
    link = f"udpout:127.0.0.1:{udp_port}"
    args = ["--state-dir", str(state), "--signing-setup-link", link]
    cfg = SitlConfig(fly="none", speed="1", gcs=[link], autopilot_args=args)
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", 0))
    raw.settimeout(0.2)
    heard = bytearray()
    with Sitl(cfg) as sitl:
        setup = CliRunner().invoke(
            gcs_cli,
            [
                "signing",
                "setup",
                str(key_file),
                "--connect",
                f"udpin:127.0.0.1:{udp_port}",
                "--timeout",
                "60",
            ],
        )
        assert setup.exit_code == 0, setup.output + sitl.text("autopilot")
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{udp_port}", source_system=255,
                                         source_component=190)  # fmt: skip
        gcs.setup_signing(key, sign_outgoing=True)
        gcs.message_hooks.append(lambda _c, m: heard.extend(m.get_msgbuf()))
        try:
            hb = gcs.wait_heartbeat(timeout=10)
            assert hb is not None and hb.get_signed()
            (vehicle,) = gcs.clients  # the autopilot's GCS endpoint
            gcs.mav.param_request_read_send(1, 1, b"", 2)  # the signing client is answered
            value = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=5,
                                   condition="PARAM_VALUE.param_index==2")  # fmt: skip
            assert value is not None and value.get_signed()
            while len(heard) <= 1000:  # enough of what it sends to look for the key in
                assert gcs.recv_match(blocking=True, timeout=5) is not None

            plain = M.MAVLink(None, srcSystem=255, srcComponent=192)
            assert not _answered(raw, vehicle, _param_request(plain, 3), 3)  # unsigned
            assert not _answered(raw, vehicle, _param_request(plain, 3, mavlink1=True), 3)
            other = _signer(os.urandom(32), link_id=7)
            assert not _answered(raw, vehicle, _param_request(other, 3), 3)  # wrong key
            late = _signer(key, link_id=8, timestamp=now_timestamp() - 120 * TICKS_PER_S)
            assert not _answered(raw, vehicle, _param_request(late, 3), 3)  # 2 minutes old
            good = _signer(key, link_id=9)
            captured = _param_request(good, 4)
            assert _answered(raw, vehicle, captured, 4)  # a signed frame from anywhere counts
            assert not _answered(raw, vehicle, captured, 4)  # ... once: the replay is refused
        finally:
            gcs.close()
            raw.close()
        sitl.stop("autopilot")
        sitl.wait("autopilot", timeout_s=10)  # drains its output
        out = sitl.text("autopilot")
    for reason in ("unsigned", "mavlink1", "bad_signature", "stale", "replayed"):
        assert f"signing: refused 1 {reason} frame(s)" in out, out
    assert "signing on: key" in out
    # kept: the key (owner-only) and our time stamp, at least that of the last good frame
    assert read_key(state / "signing_key") == key
    assert (state / "signing_key").stat().st_mode & 0o077 == 0
    stamp = int((state / "signing_timestamp").read_text())
    assert stamp >= int.from_bytes(captured[-12:-6], "little")
    assert VehicleSigning(None, state).key == key  # a restart signs with it again
    # the key never shows: not in the logs, nor in anything the vehicle sent (a tlog's content)
    for text in (out, setup.output):
        assert key.hex() not in text
    assert key not in bytes(heard) and len(heard) > 1000


def test_a_bad_key_file_is_a_usage_error(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    bad = tmp_path / "bad.key"
    bad.write_text("not a key\n")
    with pytest.raises(SigningError):
        read_key(bad)
    assert autopilot_main(["serve", "--signing-key", str(bad), "--no-gcs"]) == 2
    err = capsys.readouterr().err
    assert "not a signing key" in err and "Traceback" not in err


def test_signing_key_file_then_turned_off_by_a_signed_zero_key(tmp_path: Path) -> None:
    """In process (the node and ports of autopilot serve, on UDP): --signing-key's path,
    and SETUP_SIGNING off."""
    from autopilot.node import AutopilotNode, AutopilotOptions
    from autopilot.serve import Ports
    from autopilot.supervisor import Variant
    from mavcontract.presets import get_preset

    key = write_key(tmp_path / "k.key")
    signing = VehicleSigning(tmp_path / "k.key", None, setup_link="udpin:127.0.0.1:0")
    opts = AutopilotOptions(get_preset("paper"), Variant.DUAL, None, gcs=["udpin:127.0.0.1:0"])
    node = AutopilotNode(opts, echo=lambda _text: None)
    ports = Ports(None, opts.gcs)
    signing.apply(ports.gcs)
    node.gcs.setup_signing = lambda m, peer: signing.on_setup_signing(
        m, ports.gcs, ports.gcs[peer[0]]
    )
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.05)
    to = ports.gcs[0].local_address

    def poll() -> None:  # one pass of the serve loop
        for link, sender, msgs in ports.wait(0.05):
            for m in msgs:
                ports.send(node.on_gcs(m, (link, sender), time.monotonic()), (link, sender))

    def answered(frame: bytes, index: int) -> bool:
        sock.sendto(frame, to)
        for _ in range(10):
            poll()
            try:
                data = sock.recvfrom(65535)[0]
            except TimeoutError:
                continue
            if any(m.get_type() == "PARAM_VALUE" and m.param_index == index
                   for m in M.MAVLink(None).parse_buffer(data) or []):  # fmt: skip
                return True
        return False

    try:
        signer = _signer(key, link_id=3)
        plain = M.MAVLink(None, srcSystem=255, srcComponent=192)
        assert answered(_param_request(signer, 1), 1)
        assert not answered(_param_request(plain, 1), 1)
        off = M.MAVLink_setup_signing_message(1, 1, [0] * 32, 0)
        sock.sendto(bytes(off.pack(signer)), to)
        poll()
        assert signing.key is None and answered(_param_request(plain, 2), 2)
    finally:
        ports.close()
        sock.close()
    stamp_file = tmp_path / "k.key.timestamp"  # no state dir: beside the key file
    assert int(stamp_file.read_text()) > now_timestamp() - 60 * TICKS_PER_S


@settings(max_examples=150, deadline=None)
@given(raw=st.binary(max_size=64) | st.sampled_from([b"1e400", b"-5", b"true", b"1.5", b"[1]",
                                                     b"281474976710656", b'"12"']))  # fmt: skip
def test_any_time_stamp_file_gives_a_time_stamp_or_zero_with_one_line(
    tmp_path_factory: pytest.TempPathFactory, raw: bytes
) -> None:
    path = tmp_path_factory.mktemp("state") / "signing_timestamp"
    path.write_bytes(raw)
    stamp, note = read_timestamp(path)
    assert 0 <= stamp <= MAX_TIMESTAMP
    if note is None:  # taken: exactly the integer written there
        assert stamp == int(raw.decode()) and path.read_bytes() == raw
    else:  # set aside, kept as it was
        assert stamp == 0 and "\n" not in note and "signing_timestamp" in note
        assert path.with_name("signing_timestamp.corrupt").read_bytes() == raw


def test_the_time_stamp_file_written_is_read_back(tmp_path: Path) -> None:
    """What the vehicle saves is what it starts from (the later of it and the clock)."""
    state = tmp_path / "state"
    ahead = now_timestamp() + 3600 * TICKS_PER_S  # an hour ahead of the clock
    write_key(tmp_path / "k.key")
    (state).mkdir()
    (state / "signing_timestamp").write_text(f"{ahead}\n")
    first = VehicleSigning(tmp_path / "k.key", state)
    first.apply([])
    assert first.state is not None and first.state.timestamp >= ahead
    first.save(force=True)
    assert read_timestamp(state / "signing_timestamp") == (first.state.timestamp, None)
