"""In-process flight speed of this tree beside another checkout, flight against flight.

This machine's speed jumps by up to 2x within seconds to minutes (see the README's
Speed section), so two trees timed one after the other in separate runs can differ
by the host alone. Here each tree has one long-lived interpreter (``PYTHONPATH`` set
to it, the same venv) that waits for orders; the parent has them fly one flight
each in turn, back to back (the order alternating pair by pair), so the two flights
of a pair meet the same host speed. Each flight is timed on its process's CPU clock
(``time.process_time``) inside its worker, after one warm-up flight of each kind.

Prints, per flight kind, each side's best and median real-time factor (simulated
seconds per wall second of the flight loop, as ``sim run`` and
``flight_speed.py`` report it) and simulated seconds per CPU second of the whole
``fly()`` call (set-up and metrics included), with the median of the pairs'
ratios (this / base) and its quartiles: the figures to trust.

    python benchmarks/paired_flights.py --base /work/s8-base [--pairs 30] [--paths T2,T4]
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

_WORKER = r"""
import json, sys, time
try:
    from mavcontract.presets import get_preset
except ImportError:  # a tree from before the contract package (e.g. 22d1c61, issue 15's figures)
    from autopilot.params import get_preset
from sim.run import fly
from autopilot.supervisor import Variant
preset = get_preset("paper")
print("READY", flush=True)
for line in sys.stdin:
    est, path, seed = line.split()
    c0 = time.process_time()
    r = fly(path, Variant.DUAL, preset, seed=int(seed), estimator=est)
    cpu = time.process_time() - c0
    print(json.dumps({"cpu_s": cpu, "sim_s": r.duration_s, "loop_s": r.wall_s}), flush=True)
"""


class Worker:
    """One tree's interpreter, flying a flight per order."""

    def __init__(self, tree: Path) -> None:
        env = dict(os.environ, PYTHONPATH=str(tree))
        pipe = subprocess.PIPE
        self.proc = subprocess.Popen([sys.executable, "-c", _WORKER], cwd=tree, env=env,
                                     stdin=pipe, stdout=pipe, text=True)  # fmt: skip
        if self._line() != "READY":
            raise RuntimeError(f"the worker on {tree} did not start")

    def _line(self) -> str:
        assert self.proc.stdout is not None
        line = self.proc.stdout.readline()
        if not line:
            raise RuntimeError("a worker ended early (its error is above)")
        return line.strip()

    def fly(self, est: str, path: str, seed: int) -> tuple[float, float]:
        """One flight's real-time factor (simulated seconds per wall second of its
        loop, ``FlightResult.realtime_factor``) and simulated seconds per CPU second of
        the whole ``fly`` call (set-up and metrics included)."""
        assert self.proc.stdin is not None
        self.proc.stdin.write(f"{est} {path} {seed}\n")
        self.proc.stdin.flush()
        got = json.loads(self._line())
        return float(got["sim_s"] / got["loop_s"]), float(got["sim_s"] / got["cpu_s"])

    def close(self) -> None:
        if self.proc.stdin is not None:
            self.proc.stdin.close()
        try:
            self.proc.wait(timeout=30)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()


FIGURES = ("real-time factor of the flight loop (wall)",
           "simulated s per CPU s of the whole fly() call")  # fmt: skip


def _report(title: str, got: dict[str, list[float]]) -> None:
    ratios = [a / b for a, b in zip(got["this"], got["base"], strict=True)]
    print(f"  {title}")
    for name in ("base", "this"):
        v = got[name]
        print(f"    {name:4s} best {max(v):7.1f} x   median {statistics.median(v):7.1f} x")
    q = statistics.quantiles(ratios, n=4)
    print(f"    this / base, median of the pairs {statistics.median(ratios):.3f} "
          f"(quartiles {q[0]:.3f}-{q[2]:.3f})")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the other checkout (its root)")
    ap.add_argument("--pairs", type=int, default=30, help="flights per side and kind")
    ap.add_argument("--paths", default="T2", help="comma-separated trajectories")
    ap.add_argument("--estimators", default="truth,ekf", help="truth, ekf or both")
    args = ap.parse_args()
    kinds = [(e, p) for e in args.estimators.split(",") for p in args.paths.split(",")]
    workers = {"this": Worker(HERE), "base": Worker(args.base.resolve())}
    try:
        for est, path in kinds:  # warm-up: kernels, caches
            for w in workers.values():
                w.fly(est, path, 0)
        print(f"{args.pairs} pairs per kind, the two flights of a pair back to back; "
              f"this = {HERE}, base = {args.base.resolve()}")  # fmt: skip
        for est, path in kinds:
            got: dict[str, list[tuple[float, float]]] = {"this": [], "base": []}
            for i in range(args.pairs):
                for name in ("this", "base") if i % 2 == 0 else ("base", "this"):
                    got[name].append(workers[name].fly(est, path, i % 5))
            for col, what in enumerate(FIGURES):
                _report(f"{path} switched, {est}: {what}",
                        {k: [f[col] for f in v] for k, v in got.items()})  # fmt: skip
    finally:
        for w in workers.values():
            w.close()


if __name__ == "__main__":
    main()
