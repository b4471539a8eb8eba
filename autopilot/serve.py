"""``autopilot serve``: the autopilot node (:mod:`autopilot.node`) on UDP sockets.

Sim link (default ``udpout:127.0.0.1:4560``, PX4's simulator port) and the
ground-station links (``--gcs``, each ``udpout:`` or ``udpin:``). One loop:
one ``select`` over every socket, with the timeout the node asks for (its
next heartbeat, sensor-loss deadline or timer; a SIGINT/SIGTERM ends it at
once through the stop's wake-up descriptor), then what arrived goes to the
node and what it returns is sent. No spinning, no sleeps: a lockstep step costs one wake-up.
A ground-station socket is read at most ``GCS_BATCH`` datagrams per pass, so
a flood cannot starve the vehicle link.

Signing (``autopilot.link.vehicle_signing``) belongs to the links: outgoing
frames are signed when packed, incoming ones checked when parsed.
"""

from __future__ import annotations

import contextlib
import select
import time
from collections.abc import Callable, Iterator
from typing import Any

from autopilot.control.custom import LawChoice
from autopilot.core import warm_up
from autopilot.link.gcs import GCS, Out
from autopilot.link.vehicle_signing import VehicleSigning
from autopilot.node import COMPONENT_ID, SIM, SYSTEM_ID, AutopilotNode, AutopilotOptions, _print
from autopilot.supervisor import Law
from mavcontract.process import pin_to_cpu, wakers
from mavcontract.udp import Endpoint

__all__ = ["AutopilotOptions", "Ports", "serve_autopilot"]

STOP_POLL_S = 0.25  # the longest select wait: how soon a stop() that is only a flag is seen [s]
GCS_BATCH = 50  # datagrams read from one ground-station socket per pass
DATAGRAM_BYTES = 1400  # the most we put in one datagram (under a 1500-byte Ethernet MTU)


class Ports:
    """The sockets of one autopilot: routes the node's output, reads what arrived."""

    def __init__(
        self, sim_url: str | None, gcs_urls: list[str], system_id: int = SYSTEM_ID
    ) -> None:
        self.sim = Endpoint(sim_url, system_id, COMPONENT_ID) if sim_url else None
        self.gcs = [Endpoint(u, system_id, COMPONENT_ID) for u in gcs_urls]
        self._socks = ([self.sim.sock] if self.sim else []) + [ep.sock for ep in self.gcs]

    def send(self, out: Out, requester: tuple[int, Any] | None = None) -> None:
        """Send each (destination, message): SIM, GCS (every station, and the requester
        if it is not its link's peer), or a peer (link index, address). What goes to one
        address in one call leaves as one datagram (frames back to back, as PX4 sends
        them, at most ``DATAGRAM_BYTES``): one wake-up of the receiver, not one per frame."""
        if not out:
            return
        batches: dict[tuple[int, Any], list[Any]] = {}
        for dest, msg in out:
            if dest is SIM:
                if self.sim is not None:
                    self.sim.send(msg)
                continue
            if dest is GCS:
                targets = [(i, ep.peer) for i, ep in enumerate(self.gcs)]
                if requester is not None and self.gcs[requester[0]].peer != requester[1]:
                    targets.append(requester)
            else:
                targets = [dest]
            for target in targets:
                if target[1] is not None:
                    batches.setdefault(target, []).append(msg)
        for (i, addr), msgs in batches.items():
            ep = self.gcs[i]
            frames = [ep.pack(m) for m in msgs]
            start = size = 0
            for k, frame in enumerate(frames + [b""]):
                if k == len(frames) or (size + len(frame) > DATAGRAM_BYTES and k > start):
                    with contextlib.suppress(OSError):  # peer gone: UDP is lossy; they retry
                        ep.sock.sendto(b"".join(frames[start:k]), addr)
                    start, size = k, 0
                size += len(frame)

    def wait(
        self, timeout_s: float, wake: tuple[Any, ...] = ()
    ) -> Iterator[tuple[int, Any, list[Any]]]:
        """After one select (that ``wake``'s descriptors also end): (link, sender,
        messages) per datagram; link -1 is the vehicle."""
        ready = set(select.select([*self._socks, *wake], [], [], timeout_s)[0])
        links = [(-1, self.sim)] if self.sim else []
        for i, ep in links + list(enumerate(self.gcs)):
            if ep.sock not in ready:
                continue
            for _ in range(GCS_BATCH if i >= 0 else 1):  # the vehicle sends one per step
                before = ep.datagrams_in
                msgs = ep.recv(0.0)
                if ep.datagrams_in == before:
                    break  # drained (a garbage datagram must not hide the good ones)
                yield i, ep.last_sender, msgs

    def close(self) -> None:
        for ep in ([self.sim] if self.sim else []) + self.gcs:
            ep.close()


def serve_autopilot(opts: AutopilotOptions, stop: Callable[[], bool] = lambda: False,
                    echo: Callable[[str], None] = _print) -> int:  # fmt: skip
    """Run until stopped (signal or ``stop()``); returns the exit code."""
    warm_up(opts.preset)
    node = AutopilotNode(opts, echo, record=opts.log_path is not None)
    ports = Ports(opts.sim, opts.gcs, opts.system_id)
    signing = VehicleSigning(opts.signing_key, opts.state_dir, echo, opts.signing_setup_link)
    signing.apply(ports.gcs)
    node.gcs.setup_signing = lambda m, peer: signing.on_setup_signing(
        m, ports.gcs, ports.gcs[peer[0]]
    )
    note = pin_to_cpu(opts.cpu)  # after the start-up, which may use every CPU
    if note:
        echo(note)
    echo(signing.describe())
    what = f"flying {opts.trajectory}" if opts.trajectory else (
        "waiting for a ground station (missions, modes)")  # fmt: skip
    label = LawChoice(opts.variant, opts.custom.get(Law.EULER), opts.custom.get(Law.GEOMETRIC))
    echo(f"{what} with law {label.label}, preset {opts.preset.name}; sim link {opts.sim}")
    clock = time.monotonic
    stop_fds = tuple(wakers(stop))  # a signal ends the select at once
    try:
        ports.send(node.start())
        while not stop():
            ports.send(node.tick(clock()))
            signing.save()  # the time stamp, every SAVE_S
            timeout = min(max(0.0, node.next_wake() - clock()), STOP_POLL_S)
            for link, sender, msgs in ports.wait(timeout, stop_fds):
                now = clock()
                for m in msgs:
                    if link < 0:
                        ports.send(node.on_sim(m, now))
                    else:
                        peer = (link, sender)
                        ports.send(node.on_gcs(m, peer, now), peer)
    finally:
        node.close()  # the flight log of an armed vehicle, flushed and closed
        if opts.log_path is not None:
            node.log.save(opts.log_path)
        signing.save(force=True)
        ports.close()
    return 0
