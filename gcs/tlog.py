"""tlog recording: every frame a pymavlink connection receives, in the standard format.

A tlog record is an 8-byte big-endian time stamp (microseconds since the Unix
epoch, low two bits clear as pymavlink writes them) followed by the raw
MAVLink frame; ``mavlogdump.py``, MAVExplorer and ``mavutil.mavlogfile`` read
it. Recording goes through a pymavlink message hook, because pymavlink's own
``setup_logfile`` records nothing on UDP links.

:func:`record` hooks an open connection (``gcs fly``, ``gcs log record``);
:class:`TlogRecorder` listens on a UDP port in a thread of its own and
records what arrives there (``gcs sitl`` points an extra autopilot endpoint
at it).
"""

from __future__ import annotations

import socket
import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["TlogRecorder", "record", "split_frames"]


class _Hook:
    """A message hook writing tlog records to ``out``; counts frames and bytes."""

    def __init__(self, out: BinaryIO) -> None:
        self.out = out
        self.frames = 0
        self.bytes = 0

    def __call__(self, _conn: Any, msg: Any) -> None:
        if msg.get_type() == "BAD_DATA":
            return
        usec = int(time.time() * 1e6) & ~3
        data = struct.pack(">Q", usec) + msg.get_msgbuf()
        self.out.write(data)
        self.frames += 1
        self.bytes += len(data)


def record(conn: Any, path: Path) -> tuple[_Hook, Callable[[], None]]:
    """Record everything ``conn`` receives from now on into the tlog ``path``
    (parent directories made). Returns the hook (its ``frames``/``bytes``
    counts) and the function that stops recording and closes the file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    out = path.open("wb")
    hook = _Hook(out)
    conn.message_hooks.append(hook)

    def stop() -> None:
        if hook in conn.message_hooks:
            conn.message_hooks.remove(hook)
        out.close()

    return hook, stop


def split_frames(data: bytes) -> list[bytes]:
    """The MAVLink frames of one datagram (senders may put several back to back),
    cut by their headers: v2 (0xFD) is 12 bytes + payload (+ 13 if signed), v1
    (0xFE) 8 bytes + payload. Bytes that start no frame end the cut."""
    frames = []
    i = 0
    while i + 2 <= len(data):
        if data[i] == 0xFD and i + 3 <= len(data):
            n = 12 + data[i + 1] + (13 if data[i + 2] & 0x01 else 0)
        elif data[i] == 0xFE:
            n = 8 + data[i + 1]
        else:
            break
        frames.append(data[i : i + n])
        i += n
    return frames


class TlogRecorder:
    """Listen on UDP ``127.0.0.1:port`` (0: any free port) and record every frame
    that arrives into the tlog ``path``, in a background thread, until :meth:`stop`.

    Frames are written as they came, without decoding them: a recorder beside a
    SITL at full speed must not take the CPU the lockstep needs.
    """

    def __init__(self, path: Path, port: int = 0) -> None:
        self.path = path
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.2)
        self.port = int(self.sock.getsockname()[1])
        self.frames = 0
        path.parent.mkdir(parents=True, exist_ok=True)
        self._out = path.open("wb")
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> TlogRecorder:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65535)
            except TimeoutError:
                continue
            except OSError:  # e.g. ICMP port unreachable reported on a later call
                continue
            stamp = struct.pack(">Q", int(time.time() * 1e6) & ~3)
            for frame in split_frames(data):
                self._out.write(stamp + frame)
                self.frames += 1

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._out.close()
        self.sock.close()
