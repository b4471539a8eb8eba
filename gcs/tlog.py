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

import struct
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

from pymavlink import mavutil

__all__ = ["TlogRecorder", "record"]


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


class TlogRecorder:
    """Listen on UDP ``127.0.0.1:port`` (0: any free port) and record every frame
    that arrives into the tlog ``path``, in a background thread, until :meth:`stop`."""

    def __init__(self, path: Path, port: int = 0) -> None:
        self.path = path
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}")
        self.port = int(self.conn.port.getsockname()[1])
        self.hook, self._close = record(self.conn, path)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def start(self) -> TlogRecorder:
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            self.conn.recv_match(blocking=True, timeout=0.2)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=5.0)
        self._close()
        self.conn.close()
