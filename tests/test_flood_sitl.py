"""A flood of list requests from a real pymavlink client against the lockstep SITL.

Two T2 flights with the same seed at ``--speed max``, each with a pymavlink
ground station attached; during the second it sends 2000 PARAM_REQUEST_LIST
and 2000 MISSION_REQUEST_LIST as fast as it can. The autopilot's answers stay
paced (PARAM_VALUE at the link's rate, MISSION_COUNT at most one per 0.1 s),
the whole list still arrives, and the flight is unaffected: in lockstep the
vehicle's truth log is byte for byte the quiet flight's.
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402
from pymavlink import mavutil  # noqa: E402

from autopilot.link import gcs as gcs_link  # noqa: E402
from gcs.sitl import Sitl, SitlConfig  # noqa: E402

M = mavutil.mavlink
REQUESTS = 2000


class _Station:
    """A pymavlink ground station that counts what it hears, in a thread."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190)  # fmt: skip
        self.url = f"udpout:127.0.0.1:{self.conn.port.getsockname()[1]}"
        self.values: list[Any] = []
        self.counts = 0
        self.heard = threading.Event()  # the autopilot's address is known (udpin)
        self.stop = threading.Event()
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._listen, daemon=True)
        self.thread.start()

    def _listen(self) -> None:
        while not self.stop.is_set():
            with self.lock:
                m = self.conn.recv_match(blocking=False)
            if m is None:
                time.sleep(0.001)
                continue
            self.heard.set()
            if m.get_type() == "PARAM_VALUE":
                self.values.append((time.monotonic(), m.param_index))
            elif m.get_type() == "MISSION_COUNT":
                self.counts += 1

    def flood(self) -> float:
        """Send the requests; the wall time it started."""
        t0 = time.monotonic()
        for _ in range(REQUESTS):
            with self.lock:
                self.conn.mav.param_request_list_send(1, 1)
                self.conn.mav.mission_request_list_send(1, 1, 0)
        return t0

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.conn.close()


def _fly(tmp: Path, tag: str, flood: bool) -> tuple[_Station, float, float]:
    station = _Station()
    cfg = SitlConfig(fly="T2", speed="max", gcs=[station.url], sim_log=tmp / f"sim_{tag}.npz")
    t0 = 0.0
    try:
        with Sitl(cfg) as sitl:
            assert station.heard.wait(120), sitl.text("autopilot")
            if flood:
                t0 = station.flood()
            assert sitl.wait("sim", timeout_s=300) == 0, sitl.text("sim")
            sitl.stop("autopilot")
            assert "sensor loss" not in sitl.text("autopilot"), sitl.text("autopilot")
    finally:
        station.close()
    return station, t0, time.monotonic()  # nothing counted after this


def test_a_flood_of_list_requests_is_paced_and_the_flight_unaffected(tmp_path: Path) -> None:
    quiet, _, _ = _fly(tmp_path, "quiet", flood=False)
    flooded, t0, t_end = _fly(tmp_path, "flood", flood=True)
    a = np.load(tmp_path / "sim_quiet.npz")["log"]
    b = np.load(tmp_path / "sim_flood.npz")["log"]
    assert a.shape == b.shape and a.tobytes() == b.tobytes()  # the same flight, bit for bit
    assert not quiet.values and quiet.counts == 0
    elapsed = t_end - t0
    rate = gcs_link.PARAM_BURST / gcs_link.PARAM_BURST_S
    count = 1 + max(i for _, i in flooded.values)
    # paced: never more PARAM_VALUE than the rate allows over the time they could flow,
    # where answering every request in full would have sent REQUESTS x count
    assert len(flooded.values) <= rate * elapsed + gcs_link.PARAM_BURST
    assert {i for _, i in flooded.values} == set(range(count))  # and the list is whole
    assert 1 <= flooded.counts <= elapsed / gcs_link.MISSION_LIST_MIN_S + 1
    print(f"flood over UDP: {2 * REQUESTS} requests -> {len(flooded.values)} PARAM_VALUE "
          f"({count} parameters), {flooded.counts} MISSION_COUNT in {elapsed:.1f} s wall; "
          "the flight byte-identical to the quiet one")  # fmt: skip
