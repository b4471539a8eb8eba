"""Lockstep SITL real-time factor beside the in-process ones, measured in one run.

Flies T2 (law switched, EKF on, GCS links idle) as two processes at
``--speed max`` several times and reads the vehicle's own figure (simulated
seconds per wall second of its stepping loop, printed at the end), then the
same reference in process: true state, EKF, and EKF through the MAVLink codec
(``--wire``: the SITL's code path without sockets). The ratios say what the
process split and the sockets cost.

    python benchmarks/step_cost.py ; python benchmarks/sitl_speed.py [--runs 3]
"""

from __future__ import annotations

import argparse
import re
import statistics

from autopilot.supervisor import Variant
from gcs.sitl import Sitl, SitlConfig
from mavcontract.presets import get_preset
from sim.run import fly

DONE = re.compile(r"\(([\d.]+)x real time")


def sitl_factor() -> float:
    cfg = SitlConfig(fly="T2", speed="max")  # GCS links on, as a user runs it, but idle
    with Sitl(cfg) as sitl:
        code = sitl.wait("sim", timeout_s=300)
        if code != 0:
            raise RuntimeError(sitl.text("sim"))
        m = DONE.search(sitl.text("sim"))
    if m is None:
        raise RuntimeError("the vehicle did not report its real-time factor")
    return float(m.group(1))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    preset = get_preset("paper")
    rows: dict[str, list[float]] = {
        "in process, true state": [],
        "in process, EKF": [],
        "in process, EKF + MAVLink codec": [],
        "SITL lockstep, EKF (2 processes)": [],
    }
    for seed in range(args.runs):
        rows["in process, true state"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="truth").realtime_factor
        )
        rows["in process, EKF"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="ekf").realtime_factor
        )
        rows["in process, EKF + MAVLink codec"].append(
            fly("T2", Variant.DUAL, preset, seed, estimator="ekf", wire_codec=True).realtime_factor
        )
        rows["SITL lockstep, EKF (2 processes)"].append(sitl_factor())
    sitl = statistics.median(rows["SITL lockstep, EKF (2 processes)"])
    print(f"T2 real-time factor (sim s / wall s), median of {args.runs}")
    for name, values in rows.items():
        med = statistics.median(values)
        print(f"  {name:<36} {med:8.1f}x   ({med / sitl:5.2f} x the SITL)")


if __name__ == "__main__":
    main()
