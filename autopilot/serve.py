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
from mavcontract.outbox import Outbox
from mavcontract.process import pin_to_cpu, start_up_ends, wakers
from mavcontract.udp import Endpoint

__all__ = ["AutopilotOptions", "Ports", "serve_autopilot"]

STOP_POLL_S = 0.25  # the longest select wait: how soon a stop() that is only a flag is seen [s]
GCS_BATCH = 50  # datagrams read from one ground-station socket per pass


class Ports:
    """The sockets of one autopilot: routes the node's output, reads what arrived."""

    def __init__(
        self, sim_url: str | None, gcs_urls: list[str], system_id: int = SYSTEM_ID
    ) -> None:
        self.sim = Endpoint(sim_url, system_id, COMPONENT_ID) if sim_url else None
        self.gcs = [Endpoint(u, system_id, COMPONENT_ID) for u in gcs_urls]
        self._links = ([(-1, self.sim)] if self.sim else []) + list(enumerate(self.gcs))
        self._fds = [ep.fd for _, ep in self._links]
        self._with_wake: dict[tuple[Any, ...], list[int]] = {(): self._fds}
        self.outbox = Outbox()

    def send(self, out: Out, requester: tuple[int, Any] | None = None,
             now: float | None = None) -> None:  # fmt: skip
        """Send each (destination, message): SIM at once; GCS (every station, and the
        requester if it is not its link's peer) or a peer (link index, address) through
        the :class:`~mavcontract.outbox.Outbox`, which coalesces streamed frames into
        few datagrams. An answer (``requester`` given) leaves at once, with all that
        was queued before it. ``now``: wall time [s] (default: the clock)."""
        now = time.monotonic() if now is None else now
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
            for i, addr in targets:
                if addr is not None:
                    ep = self.gcs[i]
                    self.outbox.add(ep.sock, addr, ep.pack(msg), now)
        if requester is not None:
            self.outbox.flush()
        else:
            self.outbox.flush_due(now)

    def next_due(self) -> float:
        """Wall time [s] the outbox must send by."""
        return self.outbox.due

    def flush(self) -> None:
        """Send all that the outbox holds, now."""
        self.outbox.flush()

    def wait(
        self, timeout_s: float, wake: tuple[Any, ...] = ()
    ) -> Iterator[tuple[int, Any, list[Any]]]:
        """After one select (that ``wake``'s descriptors also end): (link, sender,
        messages) per datagram; link -1 is the vehicle."""
        if wake not in self._with_wake:  # descriptors, found once: select then calls no
            self._with_wake[wake] = [*self._fds, *(w.fileno() for w in wake)]  # fileno()
        ready = select.select(self._with_wake[wake], [], [], timeout_s)[0]
        if not ready:
            return
        for i, ep in self._links:
            if ep.fd not in ready:
                continue
            for _ in range(GCS_BATCH if i >= 0 else 1):  # the vehicle sends one per step
                msgs = ep.recv_waiting()
                if msgs is None:
                    break  # drained (a garbage datagram, [], must not hide the good ones)
                yield i, ep.last_sender, msgs

    def close(self) -> None:
        self.flush()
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
    start_up_ends()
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
            now = clock()
            ports.send(node.tick(now), now=now)
            signing.save()  # the time stamp, every SAVE_S
            wake = min(node.next_wake(), ports.next_due())
            for link, sender, msgs in ports.wait(min(max(0.0, wake - now), STOP_POLL_S),
                                                 stop_fds):  # fmt: skip
                now = clock()
                for m in msgs:
                    if link < 0:
                        ports.send(node.on_sim(m, now), now=now)
                    else:
                        peer = (link, sender)
                        ports.send(node.on_gcs(m, peer, now), peer, now)
    finally:
        node.close()  # the flight log of an armed vehicle, flushed and closed
        if opts.log_path is not None:
            node.log.save(opts.log_path)
        signing.save(force=True)
        ports.close()
    return 0
