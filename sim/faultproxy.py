"""A seeded UDP fault proxy: loss, duplication, reordering, delay and corruption.

Put it on any link of the SITL (vehicle <-> autopilot, autopilot <-> ground
station). It listens on one address; whoever sends to it is the *client*,
and each datagram it gets is forwarded, with faults, to the *server*
address. Datagrams coming back from the server are relayed, with faults, to
the client that spoke last (as a ``udpin`` MAVLink end answers whoever talked
last). It works on whole datagrams and knows nothing of MAVLink, so it
imports nothing from the autopilot.

Faults, drawn per datagram and per direction from ``random.Random`` seeded
with ``(seed, direction)`` (the same seed gives the same fault sequence):

- ``loss``: probability the datagram is dropped;
- ``corrupt``: probability one random byte is replaced by another value;
- ``duplicate``: probability it is sent twice (the copy ``delay_ms`` later);
- ``reorder``: probability it is held back ``reorder_ms`` more than the
  others, so later datagrams overtake it;
- ``delay_ms``: one-way delay [ms] of every datagram.

Wiring example (the autopilot reaches the vehicle through the proxy)::

    sim serve --connect udpin:127.0.0.1:4560
    sim proxy --listen 127.0.0.1:4561 --forward 127.0.0.1:4560 --loss 0.1 --delay-ms 50
    autopilot serve --sim udpout:127.0.0.1:4561
"""

from __future__ import annotations

import contextlib
import dataclasses
import heapq
import random
import select
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

__all__ = ["Faults", "FaultProxy", "LinkStats", "parse_address"]

MAX_DATAGRAM = 65535
UP, DOWN = 0, 1  # client -> server, server -> client
IDLE_WAIT_S = 0.05  # longest sleep in select: how soon stop() is noticed


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` as (host, port); ValueError with a readable reason if not."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"{text!r} is not HOST:PORT")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"port {port_text!r} in {text!r} is not a number") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"port {port} in {text!r} is out of range")
    return host, port


@dataclass
class Faults:
    """What the proxy does to each datagram (probabilities in [0, 1], times in ms)."""

    loss: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    delay_ms: float = 0.0
    reorder_ms: float = 20.0
    corrupt: float = 0.0

    def check(self) -> None:
        """ValueError if a probability is outside [0, 1] or a time is negative."""
        for name in ("loss", "duplicate", "reorder", "corrupt"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"{name} must be a probability in [0, 1], got {p}")
        for name in ("delay_ms", "reorder_ms"):
            if not 0.0 <= getattr(self, name) < 60_000.0:
                raise ValueError(f"{name} must be in [0, 60000) ms, got {getattr(self, name)}")


@dataclass
class LinkStats:
    """Counts for one direction."""

    received: int = 0
    dropped: int = 0
    corrupted: int = 0
    duplicated: int = 0
    reordered: int = 0
    delivered: int = 0

    def text(self) -> str:
        return (f"{self.received} in, {self.delivered} out, {self.dropped} dropped, "
                f"{self.corrupted} corrupted, {self.duplicated} duplicated, "
                f"{self.reordered} reordered")  # fmt: skip


@dataclass(order=True)
class _Pending:
    due: float
    order: int
    direction: int = field(compare=False)
    data: bytes = field(compare=False)
    dest: tuple[str, int] = field(compare=False)


class FaultProxy:
    """The proxy. ``start()`` runs it on a thread, ``run(stop)`` on the caller's.

    Parameters
    ----------
    listen : (host, port)
        Where clients send (port 0: any free one, see :attr:`listen_address`).
    forward : (host, port)
        The server every client datagram goes to.
    faults, faults_back : Faults
        Faults client -> server, and server -> client (default: the same). Copied:
        change ``proxy.faults[0]`` (client -> server) or ``[1]`` while it runs.
    seed : int
        Seed of the fault draws.
    """

    def __init__(
        self, listen: tuple[str, int], forward: tuple[str, int], faults: Faults,
        faults_back: Faults | None = None, seed: int = 0,
    ) -> None:  # fmt: skip
        back = faults_back if faults_back is not None else faults
        # copies, one per direction: each can be changed on the fly (a blackout) on its own
        self.faults = [dataclasses.replace(faults), dataclasses.replace(back)]
        for f in self.faults:
            f.check()
        self.forward = forward
        self.rng = [random.Random(f"{seed}/{d}") for d in (UP, DOWN)]
        self.stats = [LinkStats(), LinkStats()]
        self.client: tuple[str, int] | None = None
        self.down = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the clients
        self.down.bind(listen)
        self.up = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # faces the server
        self.up.bind((listen[0], 0))
        for s in (self.down, self.up):
            s.settimeout(1.0)
        self._queue: list[_Pending] = []
        self._order = 0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def listen_address(self) -> tuple[str, int]:
        host, port = self.down.getsockname()
        return str(host), int(port)

    # -- running -----------------------------------------------------------------
    def start(self) -> FaultProxy:
        self._thread = threading.Thread(target=self.run, name="faultproxy", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the loop (and its thread) and close both sockets."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self.down.close()
        self.up.close()

    def __enter__(self) -> FaultProxy:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def run(self, stop: Callable[[], bool] = lambda: False) -> None:
        """Relay until ``stop()`` or :meth:`stop`; never busy-waits."""
        while not (stop() or self._stop.is_set()):
            wait = IDLE_WAIT_S
            if self._queue:
                wait = min(wait, max(0.0, self._queue[0].due - time.monotonic()))
            try:
                ready, _, _ = select.select([self.down, self.up], [], [], wait)
            except (OSError, ValueError):  # closed under us by stop()
                return
            for sock in ready:
                self._receive(sock)
            self._flush(time.monotonic())

    def _receive(self, sock: socket.socket) -> None:
        try:
            data, addr = sock.recvfrom(MAX_DATAGRAM)
        except (BlockingIOError, TimeoutError, ConnectionRefusedError, OSError):
            return  # ICMP "port unreachable" from a peer not up yet: UDP is lossy anyway
        if sock is self.down:
            self.client = addr
            self._inject(UP, data, self.forward)
        elif self.client is not None:
            self._inject(DOWN, data, self.client)

    def _inject(self, direction: int, data: bytes, dest: tuple[str, int]) -> None:
        f, rng, st = self.faults[direction], self.rng[direction], self.stats[direction]
        st.received += 1
        # draw every fault each time, so one fault's setting does not shift the others' draws
        lost, bad, dup, late = (rng.random() < p for p in (f.loss, f.corrupt, f.duplicate,
                                                           f.reorder))  # fmt: skip
        where, value = rng.randrange(max(1, len(data))), rng.randrange(1, 256)
        if lost:
            st.dropped += 1
            return
        if bad and data:
            st.corrupted += 1
            data = data[:where] + bytes([data[where] ^ value]) + data[where + 1 :]
        now = time.monotonic()
        delay = f.delay_ms * 1e-3
        if late:
            st.reordered += 1
            delay += f.reorder_ms * 1e-3
        self._push(now + delay, direction, data, dest)
        if dup:
            st.duplicated += 1
            self._push(now + delay + f.delay_ms * 1e-3, direction, data, dest)
        self._flush(now)

    def _push(self, due: float, direction: int, data: bytes, dest: tuple[str, int]) -> None:
        self._order += 1
        heapq.heappush(self._queue, _Pending(due, self._order, direction, data, dest))

    def _flush(self, now: float) -> None:
        while self._queue and self._queue[0].due <= now:
            p = heapq.heappop(self._queue)
            sock = self.up if p.direction == UP else self.down
            with contextlib.suppress(OSError):  # the peer is gone: a lost datagram
                sock.sendto(p.data, p.dest)
                self.stats[p.direction].delivered += 1

    def summary(self) -> str:
        return (f"client->server: {self.stats[UP].text()}; "
                f"server->client: {self.stats[DOWN].text()}")  # fmt: skip
