"""Per-step cost of each piece of the flight loop, measured side by side in one run.

Prints, for one representative state and reference (T2 at t = 3 s):
the Euler law, the geometric law, the supervisor, the mixer and one vehicle
step (median of interleaved repeats, microseconds per call), the ratios that
matter (geometric / Euler is what the paper's CPU claim rests on: 1297/266 =
4.9x in its Table 8), then the in-process real-time factor of whole flights
(``sim run``'s loop, sim seconds per wall second, median of several flights).

Absolute times drift on a shared machine; the ratios, measured interleaved in
the same process, are the figures to quote. The geometric/Euler ratio of the
pure laws (no supervisor: the per-flight CPU column of the campaigns runs the
supervisor for the fixed laws too) is measured on its own first: many short
interleaved pairs, one ratio per pair, median and spread of the ratios.

    python benchmarks/step_cost.py [--repeats 15] [--flights 5] [--pairs 301]
    python benchmarks/step_cost.py --laws-only --pairs 1001
    python benchmarks/step_cost.py --laws-only --pairs 1001 --runs 3 --save FILE

``--save docs/reproduction/step_cost.json`` writes what REPRODUCTION.md's CPU block
is made from (``sim reproduce report``).
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import statistics
import time
import timeit
from collections.abc import Callable
from pathlib import Path

import numpy as np

from autopilot.control.types import State
from autopilot.controller import FlightController
from autopilot.estimation.estimator import Estimator
from autopilot.supervisor import Law, Variant
from mavcontract.presets import NOISE_PRESETS, get_preset
from mavcontract.trajectory import make_trajectory
from sim.run import fly, initial_state, warm_up
from sim.vehicle import Vehicle, world_to_body


def _pieces() -> dict[str, Callable[[], object]]:
    preset = get_preset("paper")
    warm_up(preset)
    traj = make_trajectory("T2")
    ref = traj.sample(3.0)
    s0 = initial_state(traj, preset, np.random.default_rng(0))
    state = State(s0)
    ctrl = FlightController(preset, Variant.DUAL)
    euler, geometric = ctrl.laws[Law.EULER], ctrl.laws[Law.GEOMETRIC]
    cmd = geometric.update(3.0, state, ref)
    vehicle = Vehicle(preset.vehicle, s0)
    rotors = ctrl.mixer.mix(cmd)
    sup = ctrl.supervisor

    def vehicle_step() -> None:
        vehicle.state = s0  # same start each call
        vehicle.step(rotors, preset.sim.ts_s)

    sens = NOISE_PRESETS["mems"]
    ekf = Estimator(sens, preset.estimator, preset.vehicle.gravity_m_s2).ekf
    ekf.initialize(s0[0:3], s0[3:6], s0[6:10], np.zeros(3), np.zeros(3), np.full(15, 0.1))
    f_body = vehicle.specific_force()
    gps = np.concatenate([s0[0:3], s0[3:6]])
    mag = world_to_body(s0[6:10]) @ np.asarray(sens.mag_field_ned)

    return {
        "euler law": lambda: euler.update(3.0, state, ref),
        "geometric law": lambda: geometric.update(3.0, state, ref),
        "supervisor": lambda: sup.step(3.0, state, ref),
        "mixer": lambda: ctrl.mixer.mix(cmd),
        "vehicle step (RK4)": vehicle_step,
        "controller step (sup+law+mix)": lambda: ctrl.step(3.0, state, ref),
        "ekf predict (IMU)": lambda: ekf.propagate(f_body, s0[10:13], preset.sim.ts_s),
        "ekf update gps": lambda: ekf.update_gps(gps),
        "ekf update baro": lambda: ekf.update_baro(-s0[2]),
        "ekf update mag": lambda: ekf.update_mag(mag),
    }


def measure(repeats: int, number: int = 2000) -> dict[str, float]:
    """Median microseconds per call of each piece (thread CPU time), interleaved repeats."""
    pieces = _pieces()
    samples: dict[str, list[float]] = {k: [] for k in pieces}
    for _ in range(repeats):
        for name, fn in pieces.items():
            samples[name].append(timeit.timeit(fn, number=number, timer=time.thread_time)
                                 / number * 1e6)  # fmt: skip
    return {k: statistics.median(v) for k, v in samples.items()}


def law_ratio(pairs: int, number: int = 500) -> dict[str, float]:
    """Geometric / Euler cost of the pure laws (no supervisor, no mixer): ``pairs``
    interleaved (Euler, geometric, supervisor) timings of ``number`` calls each, the
    order rotating; the median, quartiles and extremes of the per-pair ratio, the
    median microseconds per call of each, and the supervisor's median ratio to the
    Euler law. Timed on this thread's CPU clock, so the time other processes hold the
    core is not counted (on a shared 2-core machine wall-clock pairs spread over
    0.1-50x)."""
    pieces = _pieces()
    timed = (pieces["euler law"], pieces["geometric law"], pieces["supervisor"])
    us: tuple[list[float], ...] = ([], [], [])
    ratios: list[float] = []
    for i in range(pairs):
        for j in range(3):
            k = (i + j) % 3
            us[k].append(timeit.timeit(timed[k], number=number, timer=time.thread_time)
                         / number * 1e6)  # fmt: skip
        ratios.append(us[1][-1] / us[0][-1])
    q1, med, q3 = np.percentile(ratios, [25, 50, 75])
    return {
        "euler_us": statistics.median(us[0]),
        "geometric_us": statistics.median(us[1]),
        "supervisor_us": statistics.median(us[2]),
        "ratio_median": float(med),
        "ratio_q1": float(q1),
        "ratio_q3": float(q3),
        "ratio_min": min(ratios),
        "ratio_max": max(ratios),
        "supervisor_ratio_median": statistics.median(
            s / e for s, e in zip(us[2], us[0], strict=True)
        ),
    }


def print_law_ratio(r: dict[str, float], pairs: int) -> None:
    print(f"pure laws, no supervisor: {pairs} interleaved pairs of 500 calls each, thread CPU time")
    print(f"  euler law      median {r['euler_us']:6.2f} us/call")
    print(f"  geometric law  median {r['geometric_us']:6.2f} us/call")
    print(f"  supervisor     median {r['supervisor_us']:6.2f} us/call "
          f"({r['supervisor_ratio_median']:.2f}x the euler law)")  # fmt: skip
    print(f"  geometric / euler  median {r['ratio_median']:.2f}x, quartiles "
          f"{r['ratio_q1']:.2f}-{r['ratio_q3']:.2f}x, range {r['ratio_min']:.2f}-"
          f"{r['ratio_max']:.2f}x   (paper Table 8 CPU: 1297 / 266 = 4.88x)")  # fmt: skip


def save_law_ratios(path: Path, runs: list[dict[str, float]], pairs: int) -> None:
    """The pure-law runs as JSON, with what ran them (REPRODUCTION.md's CPU block reads it)."""
    from sim.reproduce.campaign import git_commit

    record = {
        "command": f"python benchmarks/step_cost.py --laws-only --pairs {pairs} "
        f"--runs {len(runs)} --save {path}",
        "pairs": pairs,
        "calls_per_timing": 500,
        "commit": git_commit(),
        "date": datetime.date.today().isoformat(),
        "cpus": os.cpu_count(),
        "load_average_1min": round(os.getloadavg()[0], 2),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "runs": [{k: round(v, 4) for k, v in r.items()} for r in runs],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(record, indent=1) + "\n")


def realtime_factors(flights: int) -> dict[str, float]:
    preset = get_preset("paper")
    out = {}
    for estimator in ("truth", "ekf"):
        for variant in (Variant.EULER, Variant.GEOMETRIC, Variant.DUAL):
            rtf = [
                fly("T2", variant, preset, seed=i, estimator=estimator).realtime_factor
                for i in range(flights)
            ]
            out[f"T2 --law {variant.value} --estimator {estimator}"] = statistics.median(rtf)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--repeats", type=int, default=15)
    ap.add_argument("--flights", type=int, default=5)
    ap.add_argument("--pairs", type=int, default=301, help="pairs for the pure-law ratio")
    ap.add_argument("--laws-only", action="store_true", help="only the pure-law ratio")
    ap.add_argument("--runs", type=int, default=1, help="times to measure the pure-law ratio")
    ap.add_argument("--save", type=Path, default=None, metavar="FILE",
                    help="write the pure-law runs as JSON (docs/reproduction/step_cost.json "
                    "is what REPRODUCTION.md's CPU block is made from)")  # fmt: skip
    args = ap.parse_args()
    runs = []
    for _ in range(args.runs):
        runs.append(law_ratio(args.pairs))
        print_law_ratio(runs[-1], args.pairs)
    if args.save is not None:
        save_law_ratios(args.save, runs, args.pairs)
        print(f"written {args.save}")
    if args.laws_only:
        return
    us = measure(args.repeats)
    print(f"per-step cost, median of {args.repeats} interleaved repeats (us/call)")
    for name, v in us.items():
        print(f"  {name:<32} {v:8.2f}")
    print("ratios")
    print(f"  geometric / euler law            {us['geometric law'] / us['euler law']:8.2f}x"
          "   (paper Table 8 CPU: 1297 / 266 = 4.88x)")  # fmt: skip
    print(f"  supervisor / euler law           {us['supervisor'] / us['euler law']:8.2f}x")
    updates = us["ekf update gps"] * 10 + (us["ekf update baro"] + us["ekf update mag"]) * 20
    per_step_ekf = us["ekf predict (IMU)"] + updates / 100.0
    ctrl_us = us["controller step (sup+law+mix)"]
    print(f"  ekf per 10 ms step / controller  {per_step_ekf / ctrl_us:8.2f}x"
          "   (predict + GPS 10 Hz, baro and mag 20 Hz)")  # fmt: skip
    print(f"  vehicle step / controller step   "
          f"{us['vehicle step (RK4)'] / us['controller step (sup+law+mix)']:8.2f}x")  # fmt: skip
    print(f"in-process real-time factor, median of {args.flights} flights (sim s / wall s)")
    for name, v in realtime_factors(args.flights).items():
        print(f"  {name:<44} {v:8.0f}x")


if __name__ == "__main__":
    main()
