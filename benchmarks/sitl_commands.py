"""The SITL as a user runs it, timed side by side in one run (issue 12's speed targets).

For each of ``--runs`` rounds, in turn:

- ``gcs --help``: the whole command, wall time;
- ``gcs sitl --fly T3 --speed max`` (vehicle + autopilot + the tlog recorder,
  one client attached): whole command wall time, and its lockstep speed;
- ``gcs fly T3`` (its own SITL at ``--speed max``, mission upload, arm, fly,
  land, disarm): whole command wall time, and its lockstep speed.

The speed is simulated seconds per wall second over the flight, read from the
command's tlog: GLOBAL_POSITION_INT's ``time_boot_ms`` (the autopilot's sim
clock) against the tlog's own wall-clock stamp of each message, first to
last. Kernels are warm (one untimed ``gcs fly T1`` first). Medians are printed.
With ``--before DIR`` another checkout (e.g. the main branch, with its own
``.venv``) is timed in turn with this one, round by round, under the same load.

    python benchmarks/sitl_commands.py [--runs 3] [--before ../main]
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from pymavlink import mavutil

ROOT = Path(__file__).resolve().parent.parent


def _t3_run_s() -> str:
    """Sim seconds of ``gcs sitl --fly T3``'s flight (alignment run-in, T3, 2 s after):
    ``gcs sitl`` now runs until Ctrl-C unless given ``--duration``."""
    from mavcontract.presets import get_preset
    from mavcontract.trajectory import make_trajectory

    return repr(get_preset("paper").estimator.align_s + make_trajectory("T3").duration_s + 2.0)


def _run(tree: Path, args: list[str]) -> float:
    """Wall seconds of one ``gcs`` command run in ``tree`` with its own venv (must succeed)."""
    python = tree / ".venv" / "bin" / "python"
    cmd = [str(python if python.exists() else sys.executable), "-m", "gcs.cli", *args]
    t0 = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=tree)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
    return wall


def tlog_speed(path: Path) -> float:
    """Sim seconds per wall second between the first and last GLOBAL_POSITION_INT."""
    log = mavutil.mavlogfile(str(path))
    first = last = None
    while (m := log.recv_match(type="GLOBAL_POSITION_INT")) is not None:
        first = first or (m.time_boot_ms, m._timestamp)
        last = (m.time_boot_ms, m._timestamp)
    if first is None or last is None or last[1] <= first[1]:
        raise RuntimeError(f"{path}: no flight in the tlog")
    return (last[0] - first[0]) / 1e3 / (last[1] - first[1])


def _round(tree: Path, tmp: Path, rows: dict[str, list[float]]) -> None:
    rows["gcs --help [s]"].append(_run(tree, ["--help"]))
    sitl_tlog, fly_tlog = tmp / "sitl.tlog", tmp / "fly.tlog"
    rows["gcs sitl --fly T3 --speed max [s]"].append(_run(
        tree, ["sitl", "--fly", "T3", "--speed", "max", "--sim-port", "0",
               "--duration", _t3_run_s(), "--tlog", str(sitl_tlog)]))  # fmt: skip
    rows["gcs fly T3 [s]"].append(_run(tree, ["fly", "T3", "--tlog", str(fly_tlog)]))
    sitl, fly = tlog_speed(sitl_tlog), tlog_speed(fly_tlog)
    rows["gcs sitl: lockstep speed [x]"].append(sitl)
    rows["gcs fly: lockstep speed [x]"].append(fly)
    rows["gcs fly / gcs sitl speed [%]"].append(100.0 * fly / sitl)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--before", type=Path, default=None,
                    help="Another checkout (own .venv) timed in turn with this one.")  # fmt: skip
    args = ap.parse_args()
    trees = [ROOT] if args.before is None else [args.before.resolve(), ROOT]
    names = (
        "gcs --help [s]",
        "gcs sitl --fly T3 --speed max [s]",
        "gcs sitl: lockstep speed [x]",
        "gcs fly T3 [s]",
        "gcs fly: lockstep speed [x]",
        "gcs fly / gcs sitl speed [%]",
    )
    rows: dict[Path, dict[str, list[float]]] = {tree: {k: [] for k in names} for tree in trees}
    tmp = Path(tempfile.mkdtemp(prefix="sitl_speed_"))
    for tree in trees:  # warm kernel caches
        _run(tree, ["fly", "T1", "--tlog", str(tmp / "warm.tlog")])
    for _ in range(args.runs):
        for tree in trees:
            _round(tree, tmp, rows[tree])
    print(f"median of {args.runs} rounds, trees timed in turn (each value in brackets)")
    for tree in trees:
        print(tree)
        for name, values in rows[tree].items():
            shown = ", ".join(f"{v:.2f}" for v in values)
            print(f"  {name:<36} {statistics.median(values):8.2f}   [{shown}]")


if __name__ == "__main__":
    main()
