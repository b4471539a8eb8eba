"""CPU per lockstep step of the SITL's two cores in one process, no sockets.

The vehicle core (``sim.hil.VehicleCore``) and the autopilot node
(``autopilot.node.AutopilotNode``) exchange packed MAVLink bytes as the two
processes do, and every frame for a ground station is packed as the runner
packs it. Two flights, as the issue-12 commands fly them:

- ``trajectory``: the T3 reference named at start (``gcs sitl --fly T3``), the
  link's default streams;
- ``mission``: the vehicle on the ground, the T3 mission uploaded over the
  mission protocol, armed and put in AUTO.MISSION, with ``gcs fly``'s streams
  (DEBUG_VECT ``SUP`` every step, the track at 10 Hz).

Prints the median over armed steps of each side's process CPU time [us]: the
vehicle, the autopilot's step up to its reply, and its follow-up (telemetry,
failsafes, logs), with a digest of every ground frame (bit-identity checks
between trees). What this leaves out is what the two processes add: system
calls, wake-ups and cache refills (the SITL's step is about twice this).
Run it in each tree (``PYTHONPATH=tree``) to compare them.

    python benchmarks/lockstep_cost.py [--steps 7000] [--kind trajectory|mission|both]
"""

from __future__ import annotations

import argparse
import hashlib
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from autopilot.core import warm_up
from autopilot.node import SIM, AutopilotNode, AutopilotOptions
from autopilot.supervisor import Variant
from gcs.missionfile import FileItem, read
from mavcontract.presets import get_preset
from mavcontract.udp import Endpoint, mavlink
from sim.cli import _start_on
from sim.hil import ServeOptions, VehicleCore

try:
    from gcs.link import mission_item_messages
except ImportError:  # a tree from before it had one (run with PYTHONPATH=that tree)
    from gcs.link import _to_msg

    def mission_item_messages(items: list[FileItem]) -> list[Any]:
        return [_to_msg(i, it) for i, it in enumerate(items)]


ROOT = Path(__file__).resolve().parent.parent
M = mavlink
PEER = (0, ("127.0.0.1", 1))  # the ground station's peer token, as a runner gives it
#: what gcs fly asks for: the supervisor vector every step, position and reference at 10 Hz
FLY_STREAMS = (
    (M.MAVLINK_MSG_ID_DEBUG_VECT, 10_000),
    (M.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 100_000),
    (M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED, 100_000),
)


class Bench:
    """One vehicle core and one autopilot node, bytes between them."""

    def __init__(self, mission: bool) -> None:
        preset = get_preset("paper")
        if mission:
            opts = ServeOptions(speed=math.inf, scenario="T3", duration_s=1e9)
        else:
            start, align_s = _start_on("T3", 0)
            opts = ServeOptions(speed=math.inf, scenario="T3", start=start, run_in_s=align_s,
                                duration_s=1e9)  # fmt: skip
        self.core = VehicleCore(opts)
        warm_up(preset)
        self.node = AutopilotNode(AutopilotOptions(preset, Variant.DUAL, None if mission else "T3",
                                                   gcs=["udpout:127.0.0.1:9"], speed=math.inf),
                                  echo=lambda _line: None)  # fmt: skip
        self.vep, self.aep, self.gep = (Endpoint("udpout:127.0.0.1:9", 1, c) for c in (51, 1, 1))
        self.station, self.rx = M.MAVLink(None, 255, 190), M.MAVLink(None)
        self.digest = hashlib.sha256()
        self.inbox: list[Any] = []
        self.listen = mission  # parse ground frames (mission protocol replies) until flying
        self.wall = 0.0  # the runner's monotonic clock [s]: 0.5 ms a step (about 20x)

    def ground(self, out: list[tuple[Any, Any]]) -> list[Any]:
        """Pack the ground-station frames of ``out`` (digest them); the vehicle's back."""
        sim = []
        for dest, msg in out:
            if dest is SIM:
                sim.append(msg)
                continue
            frame = self.gep.pack(msg)
            self.digest.update(frame)
            if self.listen:
                self.inbox.extend(self.rx.parse_buffer(frame) or [])
        return sim

    def send(self, msg: Any) -> None:
        wire = self.rx.decode(bytearray(msg.pack(self.station)))
        self.ground(self.node.on_gcs(wire, PEER, self.wall))

    def command(self, cmd: int, *params: float) -> None:
        p = [*params, *[0.0] * (7 - len(params))]
        self.send(self.station.command_long_encode(1, 1, cmd, 0, *p))


def fly(kind: str, steps: int) -> dict[str, float | str]:
    """Fly ``steps`` lockstep steps; medians over armed steps of each side's CPU [us]."""
    mission = kind == "mission"
    b = Bench(mission)
    core, node = b.core, b.node
    clock = time.process_time
    spent = {"vehicle": 0.0, "autopilot step": 0.0, "follow-up": 0.0}
    per_step: list[list[float]] = []
    to_vehicle = b.ground(node.start() + node.tick(0.0))
    msgs = [r for m in b.aep.parse(b"".join(b.aep.pack(m) for m in to_vehicle))
            for r in core.receive(m, 0.0)]  # fmt: skip
    items = []
    if mission:
        plan = read(ROOT / "mission_files" / "T3.waypoints")  # this tree's file, for both
        items = mission_item_messages(plan.items)
        for msg_id, interval_us in FLY_STREAMS:
            b.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, interval_us)
    phase = "align" if mission else "fly"
    for _ in range(steps):
        t0 = clock()
        data = b.vep.parse(b"".join(b.vep.pack(m) for m in msgs))
        t1 = clock()
        reply = [r for m in data for r in b.ground(node.on_sim(m, b.wall))]
        back = b.aep.parse(b"".join(b.aep.pack(m) for m in reply))
        t2 = clock()
        b.ground(node.tick(b.wall))
        t3 = clock()
        msgs = [r for m in back for r in core.receive(m, b.wall)]
        t4 = clock()
        b.wall += 0.0005
        spent["vehicle"] += (t1 - t0) + (t4 - t3)
        spent["autopilot step"] += t2 - t1
        spent["follow-up"] += t3 - t2
        if phase == "align":
            snap = node.snapshot()
            if snap is not None and snap.prearm_ok:
                b.send(b.station.mission_count_encode(1, 1, len(items), 0))
                phase = "upload"
        elif phase == "upload":
            for m in b.inbox:
                if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST"):
                    b.send(items[m.seq])
                elif m.get_type() == "MISSION_ACK":
                    b.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    b.command(M.MAV_CMD_DO_SET_MODE, 1 | 128, 4, 4)  # PX4 AUTO.MISSION
                    phase, b.listen = "fly", False
        b.inbox.clear()
        if phase == "fly" and node.ap.armed:
            per_step.append(list(spent.values()))
    if len(per_step) < 2:
        raise SystemExit(f"{kind}: the vehicle never flew (phase {phase})")
    steps_us = np.diff(np.array(per_step), axis=0) * 1e6
    out: dict[str, float | str] = {k: float(np.median(steps_us[:, i])) for i, k in enumerate(spent)}
    out["total"] = float(np.median(steps_us.sum(axis=1)))
    out["armed steps"] = float(len(per_step))
    out["digest"] = b.digest.hexdigest()[:16]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=7000)
    ap.add_argument("--kind", choices=("trajectory", "mission", "both"), default="both")
    a = ap.parse_args()
    for kind in ("trajectory", "mission") if a.kind == "both" else (a.kind,):
        r = fly(kind, a.steps)
        cols = ", ".join(f"{k} {r[k]:.1f}" for k in ("vehicle", "autopilot step", "follow-up"))
        print(f"{kind:10s} per armed step [us CPU, median]: {cols}, total {r['total']:.1f}"
              f"  ({r['armed steps']:.0f} steps; ground frames {r['digest']})")  # fmt: skip


if __name__ == "__main__":
    main()
