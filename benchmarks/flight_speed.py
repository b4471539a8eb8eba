"""In-process flight speed of this tree beside another checkout of the project, in one run.

Each side runs in its own fresh interpreter with ``PYTHONPATH`` set to its tree
(same venv, so the same numpy, numba and Python), the sides alternating
``--runs`` times. A run flies ``sim run``'s loop (``sim.run.fly``) on T2 with the
switched law, ``--flights`` flights on true state and as many on the EKF (after
one warm-up flight each), and reports the median real-time factor (simulated
seconds per wall second) and the same per CPU second of the process (less
disturbed by other load on a shared machine), each the best of the run's
flights (the least disturbed one, as ``timeit`` takes the minimum). With
``--campaign`` each run also times the Table 8 campaign (T1-T4 x 3 laws x
``--seeds`` seeds, paper preset, EKF) on a Dask LocalCluster of ``--workers``
processes, cluster start included.

Prints the median over runs of each figure, the spread (min-max), and the
ratio this tree / the other.

    python benchmarks/flight_speed.py --base /work/campaign-base [--runs 5] [--flights 5]
    python benchmarks/flight_speed.py --base ../old --campaign --runs 3

A base from before the contract package (``autopilot.params``, e.g. 22d1c61,
where issue 15 quoted its figures) works too.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

_RUN = r"""
import json, statistics, sys, time
try:
    from mavcontract.presets import get_preset
except ImportError:  # a tree from before the contract package (e.g. 22d1c61, issue 15's figures)
    from autopilot.params import get_preset
from sim.run import fly
from autopilot.supervisor import Variant
flights, campaign, seeds, workers = (int(a) for a in sys.argv[1:5])
preset = get_preset("paper")
out = {}
for est in ("truth", "ekf"):
    fly("T2", Variant.DUAL, preset, seed=0, estimator=est)  # warm-up: kernels, caches
    wall, cpu = [], []
    for i in range(flights):
        c0 = time.process_time()
        r = fly("T2", Variant.DUAL, preset, seed=i, estimator=est)
        cpu.append(r.duration_s / (time.process_time() - c0))
        wall.append(r.realtime_factor)
    out[est] = max(wall)  # the least disturbed flight (as timeit's min)
    out[est + "_cpu"] = max(cpu)
if campaign:
    from sim.reproduce.campaign import dask_client, run_campaign
    from sim.reproduce.tables import table8
    specs = table8(seeds, "paper", "ekf", ("T1", "T2", "T3", "T4"))
    t0 = time.perf_counter()
    with dask_client(workers=workers) as client:
        rows = run_campaign(specs, client)
    out["campaign_s"] = time.perf_counter() - t0
    assert len(rows) == len(specs)
print("RESULT " + json.dumps(out))
"""

LABELS = {
    "truth": "T2 switched, true state: real-time factor (wall)",
    "truth_cpu": "T2 switched, true state: sim s per CPU s",
    "ekf": "T2 switched, EKF: real-time factor (wall)",
    "ekf_cpu": "T2 switched, EKF: sim s per CPU s",
    "campaign_s": "Table 8 campaign (T1-T4 x 3 laws x seeds, EKF) [s]",
}


def one_run(tree: Path, flights: int, campaign: bool, seeds: int, workers: int) -> dict[str, float]:
    """One fresh interpreter on ``tree``; its figures."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    args = [str(flights), str(int(campaign)), str(seeds), str(workers)]
    proc = subprocess.run([sys.executable, "-c", _RUN, *args], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the other checkout (its root)")
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--flights", type=int, default=5)
    ap.add_argument("--campaign", action="store_true", help="also time the Table 8 campaign")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    args = ap.parse_args()
    trees = {"this": HERE, "base": args.base.resolve()}
    got: dict[str, list[dict[str, float]]] = {k: [] for k in trees}
    for i in range(args.runs):
        for name in trees if i % 2 == 0 else list(trees)[::-1]:
            got[name].append(one_run(trees[name], args.flights, args.campaign, args.seeds,
                                     args.workers))  # fmt: skip
    print(f"{args.runs} alternating runs per side, {args.flights} flights each; "
          f"this = {trees['this']}, base = {trees['base']}; medians (min-max)")  # fmt: skip
    for key, label in LABELS.items():
        if key not in got["this"][0]:
            continue
        med = {k: statistics.median(r[key] for r in v) for k, v in got.items()}
        span = {k: (min(r[key] for r in v), max(r[key] for r in v)) for k, v in got.items()}
        unit = "s" if key.endswith("_s") else "x"
        print(f"  {label}")
        for k in ("base", "this"):
            print(f"    {k:4s} {med[k]:8.1f} {unit}  ({span[k][0]:.1f}-{span[k][1]:.1f})")
        print(f"    this / base {med['this'] / med['base']:.2f}")


if __name__ == "__main__":
    main()
