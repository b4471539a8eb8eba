"""The UDP fault proxy, alone and on both SITL links (real processes on 127.0.0.1)."""

from __future__ import annotations

import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from gcs.link import download_mission, upload_mission
from gcs.missionfile import make_mission
from gcs.sitl import Sitl, SitlConfig
from mavcontract.trajectory import make_trajectory
from sim.faultproxy import FaultProxy, Faults

LOCAL = ("127.0.0.1", 0)


def _socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(LOCAL)
    s.settimeout(0.5)
    return s


def _drain(sock: socket.socket, quiet_s: float) -> list[bytes]:
    got = []
    sock.settimeout(quiet_s)
    while True:
        try:
            got.append(sock.recvfrom(65535)[0])
        except TimeoutError:
            return got


def _send(src: socket.socket, dst: socket.socket, to: tuple[str, int], texts: list[str],
          passed: Any) -> list[bytes]:  # fmt: skip
    """Send in chunks the socket buffers can hold (waiting until the proxy has them all)."""
    got: list[bytes] = []
    for i in range(0, len(texts), 25):
        for text in texts[i : i + 25]:
            src.sendto(text.encode(), to)
        end = time.monotonic() + 5.0
        while passed() < min(i + 25, len(texts)) and time.monotonic() < end:
            time.sleep(0.001)
        got += _drain(dst, 0.01)
    return got + _drain(dst, 0.3)


def _relay(faults: Faults, n: int, seed: int = 0) -> tuple[list[bytes], list[bytes], FaultProxy]:
    """Send n numbered datagrams client -> server and n replies back; what each end got."""
    client, server = _socket(), _socket()
    with FaultProxy(LOCAL, server.getsockname(), faults, seed=seed) as fp:
        at_server = _send(client, server, fp.listen_address, [f"up {i:05d}" for i in range(n)],
                          lambda: fp.stats[0].received)  # fmt: skip
        at_client = _send(
            server,
            client,
            fp.up.getsockname(),
            [f"down {i:05d}" for i in range(n)],
            lambda: fp.stats[1].received,
        )
    client.close()
    server.close()
    return at_server, at_client, fp


def test_loss_duplication_corruption_are_seeded_and_counted() -> None:
    faults = Faults(loss=0.1, duplicate=0.05, corrupt=0.05)
    up, down, fp = _relay(faults, 400)
    st_up, st_down = fp.stats
    assert st_up.received == st_down.received == 400
    for st, got, tag in ((st_up, up, "up"), (st_down, down, "down")):
        assert 10 < st.dropped < 80  # binomial(400, 0.1): 40 +- 6 sigma
        assert st.delivered == len(got) == 400 - st.dropped + st.duplicated
        sent = {f"{tag} {i:05d}".encode() for i in range(400)}
        changed = [g for g in got if g not in sent]
        assert 0 < len(changed) <= 2 * st.corrupted  # a corrupted datagram may be duplicated
    # replies went back to the client that spoke, and the same seed drops the same datagrams
    again_up, again_down, _ = _relay(faults, 400)
    assert sorted(up) == sorted(again_up) and sorted(down) == sorted(again_down)
    other_up, _, _ = _relay(faults, 400, seed=1)
    assert sorted(other_up) != sorted(up)


def test_reordering_and_delay() -> None:
    up, _, fp = _relay(Faults(reorder=0.2, reorder_ms=30.0, delay_ms=5.0), 300)
    assert len(up) == 300 and fp.stats[0].reordered > 20
    assert up != sorted(up)  # held-back datagrams arrive after later ones
    assert sorted(up) == [f"up {i:05d}".encode() for i in range(300)]


# -- the SITL through two proxies ------------------------------------------------------------
# The GCS link gets the 10 % loss, reordering and 50 ms delay. The sim link gets
# the loss, reordering, duplicates and corruption, and the 50 ms delay for 5 s of wall time
# only (about 0.5 s of flight): in lockstep every step is a
# round trip, so 50 ms each way would make the 25 s flight take over 4 minutes (the
# benchmark ``benchmarks/fault_flight.py`` flies it with the delay on both links).
SIM_LINK = Faults(loss=0.1, reorder=0.1, duplicate=0.05, corrupt=0.02)
GCS_LINK = Faults(loss=0.1, reorder=0.1, duplicate=0.05, delay_ms=50.0)


def _track(sim_log: Path, n: int) -> np.ndarray:
    log = np.load(sim_log)["log"]
    t_arm = log[log[:, 18] > 0.5][0, 0]
    k = np.round((log[:, 0] - t_arm) / 0.01).astype(int)
    out = np.full((n, 13), np.nan)
    sel = (k >= 0) & (k < n)
    out[k[sel]] = log[sel, 1:14]
    return out


def test_t2_mission_upload_and_a_reply_blackout_through_lossy_links(
    tmp_path: Path, udp_port: int
) -> None:
    gcs = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255, source_component=190)
    sim_proxy = FaultProxy(LOCAL, ("127.0.0.1", udp_port), SIM_LINK, seed=1).start()
    gcs_proxy = FaultProxy(LOCAL, gcs.port.getsockname(), GCS_LINK, seed=2).start()
    cfg = SitlConfig(fly="T2", speed="max", sim_port=udp_port, sim_log=tmp_path / "sim.npz",
                     give_up_s=60.0,  # wall seconds: far beyond the blackout
                     autopilot_sim=f"udpout:127.0.0.1:{sim_proxy.listen_address[1]}",
                     gcs=[f"udpout:127.0.0.1:{gcs_proxy.listen_address[1]}"])  # fmt: skip
    plan = make_mission("T2", 2.0)
    try:
        with Sitl(cfg) as sitl:
            assert gcs.wait_heartbeat(timeout=30) is not None, sitl.text("autopilot")
            upload_mission(gcs, plan.items, timeout_s=20.0)
            back = download_mission(gcs, timeout_s=20.0)
            # then no actuator reply at all until the vehicle says it waits (lockstep:
            # no simulated time passes), resending the step
            sim_proxy.faults[0].loss = 1.0
            assert sitl.wait_for("sim", "no actuator reply for", timeout_s=30.0)
            time.sleep(0.3)
            sim_proxy.faults[0].loss = SIM_LINK.loss
            # and a stretch with the 50 ms each way on the sim link too (lockstep
            # then steps at ~1/10 of real time, so only ~0.5 s of flight is flown so)
            for f in sim_proxy.faults:
                f.delay_ms = 50.0
            steps_before = sum(st.delivered for st in sim_proxy.stats)
            time.sleep(5.0)
            assert sum(st.delivered for st in sim_proxy.stats) > steps_before + 40
            for f in sim_proxy.faults:
                f.delay_ms = SIM_LINK.delay_ms
            assert sitl.wait("sim", timeout_s=240) == 0, sitl.text("sim")
            assert sitl.procs["autopilot"].poll() is None  # alive, not crashed or hung
            sitl.stop("autopilot")
    finally:
        gcs.close()
        sim_proxy.stop()
        gcs_proxy.stop()
    assert [(m.command, m.x, m.y) for m in back] == [
        (it.command, round(it.lat * 1e7), round(it.lon * 1e7)) for it in plan.items
    ]
    for fp in (sim_proxy, gcs_proxy):  # the faults did happen, both ways
        assert all(st.dropped > 0 and st.reordered > 0 for st in fp.stats), fp.summary()
    out = sitl.text("sim")
    assert "no actuator reply for 1 s" in out and "lockstep resumed" in out
    # the whole reference was flown, and tracked despite the blackout
    ref = make_trajectory("T2")
    n = int(round(ref.duration_s / 0.01))
    track = _track(tmp_path / "sim.npz", n)
    assert not np.isnan(track).any()
    x_ref = ref.grid(np.arange(n) * 0.01).x
    err = np.linalg.norm(track[:, 0:3] - x_ref, axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.3
