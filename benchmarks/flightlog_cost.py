"""What the flight log costs a control step: the node armed on the ground, with a state
directory (a log being written) and without, the same sensor messages fed to both.

Each ground-station message is packed once per step as ``autopilot serve``'s runner
does (the log reuses that frame), so the difference is the log's own work. Rounds
alternate between the two nodes; the minimum of each is printed (a busy machine
only adds time).

    python benchmarks/flightlog_cost.py [--rounds 8] [--steps 1000]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from pymavlink.dialects.v20 import common as M  # noqa: E402
from test_node import ARM, PAPER, Bench  # noqa: E402

from autopilot.node import SIM, AutopilotNode, AutopilotOptions  # noqa: E402
from autopilot.supervisor import Variant  # noqa: E402


def armed_bench(state: Path | None) -> Bench:
    b = Bench()
    opts = AutopilotOptions(PAPER, Variant.DUAL, None, gcs=["udpout:127.0.0.1:1"],
                            state_dir=state)  # fmt: skip
    b.node = AutopilotNode(opts, echo=b.lines.append)
    b.until(lambda: b.node.ap.estimator.aligned and b.node.guard.prearm(
        b.node.ap, True, b.node.hil.last_fix, b.node.gcs.missions, b.node.hil.charge) is None,
        3000, "pre-arm checks")  # fmt: skip
    b.send(M.MAVLink_param_set_message(1, 1, b"COM_DISARM_PRFLT", 0.0, M.MAV_PARAM_TYPE_REAL32))
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    return b


def timed(b: Bench, steps: int) -> float:
    """Microseconds per step of on_sim + tick (+ the runner's packing)."""
    node, link = b.node, M.MAVLink(None, 1, 1)
    msgs = []
    for _ in range(steps):
        msgs.append(b.sensor_msgs())
        b.j += 1

    def send(out: list[tuple[Any, Any]]) -> None:
        for dest, m in out:
            if dest is not SIM:
                m.pack(link)

    t0 = time.perf_counter()
    for ms in msgs:
        b.wall += PAPER.sim.ts_s
        for m in ms:
            send(node.on_sim(m, b.wall))
        send(node.tick(b.wall))
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--steps", type=int, default=1000)
    args = ap.parse_args()
    state = Path(tempfile.mkdtemp())
    without, with_log = armed_bench(None), armed_bench(state)
    a, b = [], []
    for _ in range(args.rounds):
        a.append(timed(without, args.steps))
        b.append(timed(with_log, args.steps))
    with_log.node.close()
    size = sum(p.stat().st_size for p in (state / "log").iterdir())
    print(f"min of {args.rounds} rounds of {args.steps} steps: no log {min(a):.1f} us/step, "
          f"log {min(b):.1f} us/step ({size} bytes logged)")  # fmt: skip


if __name__ == "__main__":
    main()
