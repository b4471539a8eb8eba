"""A MAVLink 2 endpoint on one UDP socket, with pymavlink as the codec.

Connection strings as pymavlink spells them:

- ``udpin:HOST:PORT``  bind there; answer whoever talked last (a peer is
  learnt from each datagram received, as ``mavudp(input=True)`` does);
- ``udpout:HOST:PORT`` send to that address from an ephemeral port (replies
  come back to it).

Each datagram is parsed on its own, frame by frame, so a truncated or corrupt
datagram costs only itself: pymavlink's stream parser would otherwise wait
for bytes that never come and swallow the next good frames.
Bad frames are counted, never raised. The socket never blocks: every wait is a
``select`` with a timeout, and a read or write is then one system call (a
socket with a timeout would add a ``poll`` before each, and a toggle of its
blocking mode costs two ``ioctl``; the lockstep makes several a step).
The lockstep's HIL messages go through :mod:`mavcontract.frames` (one
``struct`` call a frame) unless the link is signed; all others through
pymavlink. Every frame sent carries the next sequence number of its link
(pymavlink's ``pack`` alone does not advance it; its ``send`` does).

A bound (``udpin``) port is ours alone: no SO_REUSEADDR, so a second
process on the same port fails at once with :class:`PortInUse` (one line
naming the port and the fix) instead of sharing the datagrams with the first.

This module is the MAVLink transport shared by the autopilot, the simulated
vehicle and the ground tools; it holds no flight logic.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import socket
from collections.abc import Iterator
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

from mavcontract import frames  # noqa: E402

__all__ = ["Endpoint", "PortInUse", "check_free", "free_port", "mavlink", "parse_url"]

MAX_DATAGRAM = 65535
MAX_DRAIN = 1000  # datagrams one drain() reads at most (a flood cannot hold it forever)
_V1, _V2 = mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2
_V1_HEADER, _V2_HEADER = 6, 10  # bytes from the start marker to the payload
_SIGNATURE = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN  # 13 bytes after the CRC when signed


class PortInUse(OSError):
    """A UDP port another process has bound (another SITL instance, a ground station)."""

    def __init__(self, host: str, port: int) -> None:
        super().__init__(errno.EADDRINUSE, f"UDP port {port} ({host}) is in use by another "
                         "process: start this one as another instance (--instance N) or "
                         "stop the other")  # fmt: skip
        self.port = port

    def __str__(self) -> str:
        return str(self.strerror)


def _bind(sock: socket.socket, host: str, port: int) -> None:
    try:
        sock.bind((host, port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            sock.close()
            raise PortInUse(host, port) from None
        raise


def check_free(port: int, host: str = "127.0.0.1") -> None:
    """Raise :class:`PortInUse` if ``port`` cannot be bound now (it is released again)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        _bind(sock, host, port)


def free_port(host: str = "127.0.0.1") -> int:
    """A UDP port that was free a moment ago (for a process about to bind it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def parse_url(url: str) -> tuple[str, str, int]:
    """``(kind, host, port)`` of ``udpin:HOST:PORT`` / ``udpout:HOST:PORT``; ValueError if not."""
    parts = url.split(":")
    if len(parts) != 3 or parts[0] not in ("udpin", "udpout"):
        raise ValueError(f"connection string {url!r} is not udpin:HOST:PORT or udpout:HOST:PORT")
    kind, host, port_text = parts
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"port {port_text!r} in {url!r} is not a number") from None
    if not 0 <= port <= 65535 or (kind == "udpout" and port == 0):
        raise ValueError(f"port {port} in {url!r} is out of range")
    return kind, host or "0.0.0.0", port


class Endpoint:
    """One MAVLink endpoint.

    Parameters
    ----------
    url : str
        ``udpin:HOST:PORT`` or ``udpout:HOST:PORT``.
    system_id, component_id : int
        Our MAVLink identity for what we send.
    """

    def __init__(self, url: str, system_id: int, component_id: int) -> None:
        self.url = url
        kind, host, port = parse_url(url)
        self.kind = kind
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        if kind == "udpin":
            _bind(self.sock, host, port)
            self.peer: tuple[str, int] | None = None
        else:
            self.sock.bind(("127.0.0.1" if host.startswith("127.") else "0.0.0.0", 0))
            self.peer = (host, port)
        self.fd = self.sock.fileno()  #: the descriptor, for ``select``
        self.mav = mavlink.MAVLink(self, srcSystem=system_id, srcComponent=component_id)
        self._rx = mavlink.MAVLink(None)
        self._rx.robust_parsing = True
        self.bad_frames = 0
        self.frames_in = 0
        self.datagrams_in = 0  # good or not: "nothing came" is not "nothing good came"
        self.signing: Any = None  # a LinkSigning: what comes in must be signed (link/signing.py)
        self.last_sender: tuple[str, int] | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        """The bound (host, port): an ``udpin:...:0`` endpoint learns its port here."""
        host, port = self.sock.getsockname()
        return str(host), int(port)

    # pymavlink calls write() from its *_send methods
    def write(self, buf: bytes) -> None:
        if self.peer is None:
            return
        with contextlib.suppress(OSError):  # peer gone or buffer full: UDP is lossy, the
            self.sock.sendto(buf, self.peer)  # protocols retry

    def pack(self, msg: Any) -> bytes:
        """The frame of ``msg`` (a :class:`mavcontract.frames.Frame` or a message built
        with ``self.mav.<name>_encode(...)``), signed if the link signs, with the link's
        next sequence number."""
        mav = self.mav
        buf = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) % 256
        return buf

    def send(self, msg: Any) -> None:
        """Send one message (see :meth:`pack`)."""
        self.write(self.pack(msg))

    def send_many(self, msgs: list[Any]) -> None:
        """Send several messages in one datagram (MAVLink frames back to back):
        one wake-up for the receiver instead of one per message."""
        self.write(b"".join([self.pack(m) for m in msgs]))

    def recv(self, timeout_s: float) -> list[Any]:
        """Messages of the next datagram (waiting at most ``timeout_s`` in ``select``);
        [] on timeout."""
        ready, _, _ = select.select([self.sock], [], [], max(0.0, timeout_s))
        return (self.recv_waiting() or []) if ready else []

    def recv_waiting(self) -> list[Any] | None:
        """Messages of the datagram waiting now (one system call); None if none waits
        ([] is a datagram with no good frame in it)."""
        for _ in range(2):
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except BlockingIOError:
                return None
            except ConnectionRefusedError:  # an ICMP error of an earlier send, cleared by
                continue  # this read: what waits behind it is read next
            return self._received(data, addr)
        return None

    def _received(self, data: bytes, addr: tuple[str, int]) -> list[Any]:
        """Count a datagram, learn its sender (the peer of a ``udpin`` end), parse it."""
        self.datagrams_in += 1
        if self.kind == "udpin":
            self.peer = addr
        self.last_sender = addr
        return self.parse(data)

    def fileno(self) -> int:
        """The socket's descriptor, for ``select`` (also kept as :attr:`fd`)."""
        return self.fd

    def drain(self) -> list[Any]:
        """Messages of every datagram waiting now, without waiting for more."""
        out: list[Any] = []
        for _ in range(MAX_DRAIN):
            got = self.recv_waiting()
            if got is None:
                break
            out += got
        return out

    @contextlib.contextmanager
    def answering(self, addr: tuple[str, int] | None) -> Iterator[None]:
        """Within the block, whatever is sent goes to ``addr`` (the requester),
        not the configured peer: a second ground station gets its own answers."""
        saved = self.peer
        if addr is not None:
            self.peer = addr
        try:
            yield
        finally:
            self.peer = saved if self.kind == "udpout" else self.peer

    def parse(self, data: bytes) -> list[Any]:
        """All good frames of one datagram, each cut out by its header's length and
        decoded on its own (pymavlink checks the CRC). A bad or truncated frame costs
        one byte of scanning: the search for the next start marker resumes after
        its first byte, as pymavlink's robust parser does, without its per-byte
        stream state (the hot path: one datagram per lockstep step). A frame of an
        unknown message id cannot be checked (its CRC seed is unknown): it counts as
        bad, so garbage that looks like a header never hides the frames after it."""
        good = []
        decode = self._rx.decode
        i, n = 0, len(data)
        while i < n:
            start = data[i]
            if start == _V2 and i + _V2_HEADER <= n:
                size = _V2_HEADER + data[i + 1] + 2 + (_SIGNATURE if data[i + 2] & 1 else 0)
            elif start == _V1 and i + _V1_HEADER <= n:
                size = _V1_HEADER + data[i + 1] + 2
            else:
                if start in (_V1, _V2):
                    self.bad_frames += 1  # a header cut short
                i += 1
                continue
            m: Any = None
            if i + size <= n:
                frame = data[i : i + size]
                m = frames.unpack(frame) if start == _V2 and self.signing is None else None
                if m is None:
                    try:
                        m = decode(bytearray(frame))
                    except Exception:  # noqa: BLE001 - any codec failure is one bad frame
                        m = None
            if m is None or isinstance(m, mavlink.MAVLink_unknown):  # unknown: no CRC to check
                self.bad_frames += 1
                i += 1
                continue
            good.append(m)
            i += size
        if self.signing is not None:
            good = [m for m in good if self.signing.accept(m)]
        self.frames_in += len(good)
        return good

    def close(self) -> None:
        self.sock.close()
