"""The T2 mission flown by ``gcs fly`` with fault proxies on both links.

The vehicle sits on the ground at home; the ground station uploads the T2
mission, arms, switches to AUTO.MISSION and waits for the landing and the
disarm, as ``gcs fly T2`` does, but the autopilot reaches the vehicle through
one fault proxy and the ground station through another. Prints, per loss
rate, whether the mission completed (or how it failed), the items reached,
the wall time, and what each proxy did.

    python benchmarks/fault_flight.py --loss 0.1 --delay-ms 50 --sim-delay-ms 50
    python benchmarks/fault_flight.py --loss 0.1 0.2 0.3 --sim-delay-ms 0
"""

from __future__ import annotations

import argparse
import socket
import time
from pathlib import Path

from gcs.fly import fly_mission
from gcs.link import LinkError
from gcs.missionfile import make_mission
from gcs.sitl import Sitl, SitlConfig
from sim.faultproxy import FaultProxy, Faults

LOCAL = ("127.0.0.1", 0)


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(LOCAL)
        return int(s.getsockname()[1])


def flight(loss: float, reorder: float, delay_ms: float, sim_delay_ms: float, seed: int) -> str:
    sim_port, gcs_port = _free_port(), _free_port()
    sim_faults = Faults(loss=loss, reorder=reorder, delay_ms=sim_delay_ms)
    gcs_faults = Faults(loss=loss, reorder=reorder, delay_ms=delay_ms)
    sim_proxy = FaultProxy(LOCAL, ("127.0.0.1", sim_port), sim_faults, seed=seed).start()
    gcs_proxy = FaultProxy(LOCAL, ("127.0.0.1", gcs_port), gcs_faults, seed=seed + 1).start()
    cfg = SitlConfig(fly="none", speed="max", scenario="T2", sim_port=sim_port, give_up_s=60.0,
                     autopilot_sim=f"udpout:127.0.0.1:{sim_proxy.listen_address[1]}",
                     gcs=[f"udpout:127.0.0.1:{gcs_proxy.listen_address[1]}"])  # fmt: skip
    wall = time.monotonic()
    try:
        with Sitl(cfg) as sitl:
            try:
                s = fly_mission(f"udpin:127.0.0.1:{gcs_port}", make_mission("T2"),
                                Path("/dev/null"), 60.0, lambda _t: None)  # fmt: skip
                result = (f"{'completed' if s.completed else 'NOT completed'}, "
                          f"{len(s.reached)}/{s.nav_items} REACHED seen, "
                          f"{s.duration_s:.1f} s flown")  # fmt: skip
            except LinkError as exc:
                result = f"failed: {exc}"
            holds = sitl.text("sim").count("holding the last command")
            dead = sitl.dead()
    finally:
        sim_proxy.stop()
        gcs_proxy.stop()
    return (f"loss {loss:.2f} reorder {reorder:.2f} delay {delay_ms:g}/{sim_delay_ms:g} ms "
            f"(gcs/sim): {result}; {time.monotonic() - wall:.0f} s wall, {holds} holds, "
            f"processes exited early: {dead or 'none'}\n"
            f"  sim link: {sim_proxy.summary()}\n  gcs link: {gcs_proxy.summary()}")  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--loss", type=float, nargs="+", default=[0.1])
    ap.add_argument("--reorder", type=float, default=0.1)
    ap.add_argument("--delay-ms", type=float, default=50.0, help="one-way, GCS link")
    ap.add_argument("--sim-delay-ms", type=float, default=50.0, help="one-way, sim link")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    for loss in args.loss:
        print(flight(loss, args.reorder, args.delay_ms, args.sim_delay_ms, args.seed), flush=True)


if __name__ == "__main__":
    main()
