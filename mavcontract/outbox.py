"""Frames to ground stations, coalesced into few UDP datagrams.

MAVLink over UDP may carry several frames back to back in one datagram
(every ground tool parses a datagram as a byte stream; PX4 fills a datagram
up to the MTU before it sends). A datagram costs the sender a system call and
wakes the receiver, which on another CPU costs an inter-processor interrupt:
at ``--speed max`` a ground station would be woken at every 10 ms lockstep
step for one DEBUG_VECT. So streamed frames wait here, per address, until the
datagram is full (``max_bytes``) or the oldest frame has waited ``hold_s`` of
wall time; an answer to a request goes out at once, after what was queued
before it (order per address is kept).

At real time a 10 ms step is longer than ``hold_s``, so nothing waits more
than one step; at ``--speed max`` a ground station gets a datagram every
``hold_s`` with the frames of many steps, each still stamped with its own
autopilot time.
"""

from __future__ import annotations

import contextlib
import math
import socket
from dataclasses import dataclass, field

__all__ = ["DATAGRAM_BYTES", "HOLD_S", "Outbox"]

DATAGRAM_BYTES = 1400  # the most we put in one datagram (under a 1500-byte Ethernet MTU)
HOLD_S = 0.005  # the longest a streamed frame waits for company [s of wall time]


@dataclass
class _Queue:
    sock: socket.socket
    since: float  # wall time of the oldest frame waiting [s]
    frames: list[bytes] = field(default_factory=list)
    size: int = 0


class Outbox:
    """Frames per (socket, address) until sent; ``send`` is the only system call."""

    def __init__(self, max_bytes: int = DATAGRAM_BYTES, hold_s: float = HOLD_S) -> None:
        self.max_bytes = max_bytes
        self.hold_s = hold_s
        self._queues: dict[tuple[int, tuple[str, int]], _Queue] = {}
        self._due = math.inf  # next_due(), kept: flush_due runs at every send
        self.datagrams = 0  # sent so far

    def add(self, sock: socket.socket, addr: tuple[str, int], frame: bytes, now: float) -> None:
        """Queue ``frame`` for ``addr``; a queue that would grow past ``max_bytes``
        is sent first (a frame larger than that alone goes as its own datagram)."""
        key = (sock.fileno(), addr)
        q = self._queues.get(key)
        if q is None or q.size + len(frame) > self.max_bytes:
            if q is not None:
                self._send(key, q)
            q = self._queues[key] = _Queue(sock, now)
            self._due = min(self._due, now + self.hold_s)
        q.frames.append(frame)
        q.size += len(frame)

    def flush(self, addr: tuple[str, int] | None = None) -> None:
        """Send what waits for ``addr`` (every address if None)."""
        for key, q in list(self._queues.items()):
            if addr is None or key[1] == addr:
                self._send(key, q)
        self._due = self.next_due()

    def flush_due(self, now: float) -> None:
        """Send every queue whose oldest frame has waited ``hold_s``."""
        if now < self._due:
            return
        for key, q in list(self._queues.items()):
            if now - q.since >= self.hold_s:
                self._send(key, q)
        self._due = self.next_due()

    @property
    def due(self) -> float:
        """Wall time [s] by which :meth:`flush_due` must run next (kept up to date by
        every call; never later than :meth:`next_due`)."""
        return self._due

    def next_due(self) -> float:
        """Wall time [s] the next queue falls due (inf if none waits)."""
        return min((q.since + self.hold_s for q in self._queues.values()), default=math.inf)

    def _send(self, key: tuple[int, tuple[str, int]], q: _Queue) -> None:
        del self._queues[key]
        if not q.frames:
            return
        self.datagrams += 1
        with contextlib.suppress(OSError):  # peer gone or buffer full: UDP is lossy; they retry
            q.sock.sendto(b"".join(q.frames), key[1])
