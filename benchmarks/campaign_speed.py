"""The Table 8 campaign (T1-T4 x 3 laws x N seeds, one preset, EKF on) on a Dask
LocalCluster beside the same flights in one process, measured in one run.

Each side is timed whole, cluster start-up included (what a user waits for),
alternating the two sides ``--runs`` times; it prints medians, flights per
second and the LocalCluster's speed-up over one process.

    python benchmarks/campaign_speed.py [--seeds 10] [--runs 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from typing import Any

from sim.reproduce.campaign import dask_client, run_campaign
from sim.reproduce.tables import table8


def timed(specs: list[Any], workers: int) -> float:
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        rows = run_campaign(specs, client)
    wall = time.perf_counter() - t0
    assert len(rows) == len(specs) and all(r["exit_status"] == "complete" for r in rows)
    return wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--preset", default="paper")
    args = ap.parse_args()
    specs = table8(args.seeds, args.preset, "ekf", ("T1", "T2", "T3", "T4"))
    dask_s, serial_s = [], []
    for _ in range(args.runs):
        dask_s.append(timed(specs, args.workers))
        serial_s.append(timed(specs, 0))
    d, s = statistics.median(dask_s), statistics.median(serial_s)
    n = len(specs)
    print(
        f"Table 8 campaign: {n} flights (T1-T4 x 3 laws x {args.seeds} seeds, "
        f"preset {args.preset}, EKF), {args.runs} runs each, medians:"
    )
    print(
        f"  Dask LocalCluster ({args.workers} workers): {d:6.1f} s  {n / d:5.2f} flights/s "
        f"(min {min(dask_s):.1f}, max {max(dask_s):.1f})"
    )
    print(
        f"  one process:                    {s:6.1f} s  {n / s:5.2f} flights/s "
        f"(min {min(serial_s):.1f}, max {max(serial_s):.1f})"
    )
    print(f"  speed-up of the LocalCluster: {s / d:.2f}x")


if __name__ == "__main__":
    main()
