"""Lockstep SITL real-time factor beside the in-process ones, measured in one run.

Flies T2 (law switched, EKF on) as two processes at ``--speed max`` several
times and reads the vehicle's own figure (simulated seconds per wall second of
its stepping loop, printed at the end): once with the GCS links idle (sent to,
nobody listening), once with one plain pymavlink client attached (it receives
and parses every message, and sends a GCS HEARTBEAT once a second, as a ground
station does); then the same reference in process: true state, EKF, and EKF
through the MAVLink codec (``--wire``: the SITL's code path without sockets).
The ratios say what the process split and the sockets cost. ``--sitl-only``
skips the in-process rows; run it with ``PYTHONPATH`` set to another checkout
(and from there) to measure that one with the same script.

    python benchmarks/step_cost.py ; python benchmarks/sitl_speed.py [--runs 3]
"""

from __future__ import annotations

import argparse
import os
import re
import statistics
import threading
import time

from autopilot.supervisor import Variant
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import get_preset
from sim.run import fly

DONE = re.compile(r"\(([\d.]+)x real time")


class _Station:
    """A pymavlink ground station on an ephemeral port, in a thread: it receives and
    parses every message and sends a GCS HEARTBEAT once a second."""

    def __init__(self) -> None:
        os.environ.setdefault("MAVLINK20", "1")
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190)  # fmt: skip
        self.url = f"udpout:127.0.0.1:{self.conn.port.getsockname()[1]}"
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._listen, daemon=True)
        self.thread.start()

    def _listen(self) -> None:
        beat = 0.0
        while not self.stop.is_set():
            got = self.conn.recv_match(blocking=True, timeout=0.2)
            if got is not None and time.monotonic() > beat:
                self.conn.mav.heartbeat_send(6, 8, 0, 0, 0)  # MAV_TYPE_GCS, AUTOPILOT_INVALID
                beat = time.monotonic() + 1.0

    def close(self) -> None:
        self.stop.set()
        self.thread.join()
        self.conn.close()


def sitl_factor(client: bool = False) -> float:
    station = _Station() if client else None
    # without a client: the default GCS links, on as a user runs it, but idle (nobody listens)
    cfg = SitlConfig(fly="T2", speed="max")
    if station is not None:
        cfg.gcs = [station.url]
    try:
        with Sitl(cfg) as sitl:
            code = sitl.wait("sim", timeout_s=300)
            if code != 0:
                raise RuntimeError(sitl.text("sim"))
            m = DONE.search(sitl.text("sim"))
    finally:
        if station is not None:
            station.close()
    if m is None:
        raise RuntimeError("the vehicle did not report its real-time factor")
    return float(m.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--sitl-only", action="store_true", help="only the two SITL rows")
    args = ap.parse_args()
    preset = get_preset("paper")
    rows: dict[str, list[float]] = {
        "SITL lockstep, EKF (2 processes)": [],
        "SITL lockstep, EKF, 1 pymavlink client": [],
    }
    if not args.sitl_only:
        rows.update({"in process, true state": [], "in process, EKF": [],
                     "in process, EKF + MAVLink codec": []})  # fmt: skip
    for seed in range(args.runs):
        rows["SITL lockstep, EKF (2 processes)"].append(sitl_factor())
        rows["SITL lockstep, EKF, 1 pymavlink client"].append(sitl_factor(client=True))
        if args.sitl_only:
            continue
        rows["in process, true state"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="truth").realtime_factor
        )
        rows["in process, EKF"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="ekf").realtime_factor
        )
        rows["in process, EKF + MAVLink codec"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="ekf", wire_codec=True).realtime_factor
        )
    sitl = statistics.median(rows["SITL lockstep, EKF (2 processes)"])
    print(f"T2 real-time factor (sim s / wall s), median of {args.runs}; load average "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")  # fmt: skip
    for name, values in rows.items():
        med = statistics.median(values)
        runs = " ".join(f"{v:.1f}" for v in values)
        print(f"  {name:<40} {med:8.1f}x   ({med / sitl:5.2f} x the SITL)   runs: {runs}")


if __name__ == "__main__":
    main()
