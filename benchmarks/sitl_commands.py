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

    python benchmarks/sitl_commands.py [--runs 3]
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

GCS = [sys.executable, "-m", "gcs.cli"]


def _run(args: list[str]) -> float:
    """Wall seconds of one command (which must succeed)."""
    t0 = time.perf_counter()
    out = subprocess.run(args, capture_output=True, text=True, timeout=600)
    wall = time.perf_counter() - t0
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed:\n{out.stdout[-2000:]}{out.stderr[-2000:]}")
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


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--runs", type=int, default=3)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="sitl_speed_"))
    _run([*GCS, "fly", "T1", "--tlog", str(tmp / "warm.tlog")])  # warm kernel caches
    names = (
        "gcs --help [s]",
        "gcs sitl --fly T3 --speed max [s]",
        "  its lockstep speed [x]",
        "gcs fly T3 [s]",
        "  its lockstep speed [x]  ",
        "gcs fly / gcs sitl speed [%]",
    )
    rows: dict[str, list[float]] = {k: [] for k in names}
    for i in range(args.runs):
        rows["gcs --help [s]"].append(_run([*GCS, "--help"]))
        sitl_tlog, fly_tlog = tmp / f"sitl{i}.tlog", tmp / f"fly{i}.tlog"
        rows["gcs sitl --fly T3 --speed max [s]"].append(_run(
            [*GCS, "sitl", "--fly", "T3", "--speed", "max", "--sim-port", "0",
             "--tlog", str(sitl_tlog)]))  # fmt: skip
        rows["gcs fly T3 [s]"].append(_run([*GCS, "fly", "T3", "--tlog", str(fly_tlog)]))
        sitl, fly = tlog_speed(sitl_tlog), tlog_speed(fly_tlog)
        rows["  its lockstep speed [x]"].append(sitl)
        rows["  its lockstep speed [x]  "].append(fly)
        rows["gcs fly / gcs sitl speed [%]"].append(100.0 * fly / sitl)
    print(f"median of {args.runs} (each row's values in brackets)")
    for name, values in rows.items():
        shown = ", ".join(f"{v:.2f}" for v in values)
        print(f"  {name:<36} {statistics.median(values):8.2f}   [{shown}]")


if __name__ == "__main__":
    main()
