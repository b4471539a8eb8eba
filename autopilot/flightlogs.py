"""The autopilot's own flight logs: one tlog per arming, kept in the state directory.

Format: a MAVLink telemetry log (tlog) of what the autopilot sent its ground
stations while armed. PX4 serves ULog files and ArduPilot DataFlash logs, each
its own format that needs its own reader; ours speaks MAVLink already, and
``gcs replay``, ``mavlogdump.py``, MAVExplorer and QGC's tlog player read a
tlog as it is. Each record is an 8-byte big-endian time stamp (microseconds
since the Unix epoch, low two bits clear as pymavlink writes them) and one
MAVLink 2 frame (:mod:`gcs.tlog` writes the same records on the ground side).

What a log holds, from the arming to the disarm: first a PARAM_VALUE of every
parameter as it was at the arming (as a ULog starts with its parameters: the
thresholds ``gcs replay --what-if`` reads), then every message the autopilot
sent to every ground station (HEARTBEAT, telemetry at the rates the ground
asked for, STATUSTEXT events, MISSION_ITEM_REACHED...). Replies to one
station's requests (parameter lists, mission transfers) are not in it. The
time stamps are the arming's UTC time plus the sim time flown since, so a log
spans the flight's own time at any ``--speed``.

Where: ``<state dir>/log/NNNNNN.tlog``, NNNNNN a sequence number one above
the highest there (never reused while older logs remain). Without a state
directory nothing is logged and the list is empty.

Bounded: at each arming the oldest logs are removed until LOG_MAX_FILES
(``mavcontract.presets.SystemParams.logs_kept``) remain with the new one, so
the directory holds at most that many logs.

Cheap: a message is queued as it is returned and written at the next flush
as the frame the runner packed for its links (sequence number and signature
as sent; packed here only if no link took it), so a frame is packed once, and
the step pays a list append (``benchmarks/flightlog_cost.py``).

Never lost: records go through a buffered file (no flush or fsync per
message: the step's cost stays small), flushed to the operating system every
``FLUSH_S`` of wall time; at the disarm and when the autopilot stops (SIGINT,
SIGTERM: ``autopilot serve`` closes it on its way out) the file is flushed,
fsynced and closed. A log cut short by a kill keeps every whole record up to
its last flush; readers skip a torn last record.
"""

from __future__ import annotations

import contextlib
import os
import re
import struct
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mavcontract.udp import mavlink

__all__ = ["FLUSH_S", "LOG_DIR", "FlightLogs", "LogFile"]

LOG_DIR = "log"  # under the state directory
FLUSH_S = 1.0  # wall seconds between flushes of an open log to the operating system
_NAME = re.compile(r"^(\d{6,})\.tlog$")
_STAMP = struct.Struct(">Q")


@dataclass(frozen=True)
class LogFile:
    """One finished log: its path, size [bytes] and start (UTC, whole seconds since 1970)."""

    path: Path
    seq: int
    size: int
    time_utc: int


def _time_utc(path: Path) -> int:
    """The first record's time stamp [s since 1970], 0 if it has none (empty, foreign)."""
    try:
        with path.open("rb") as f:
            head = f.read(_STAMP.size)
    except OSError:
        return 0
    if len(head) < _STAMP.size:
        return 0
    seconds = _STAMP.unpack(head)[0] // 1_000_000
    return seconds if seconds <= 0xFFFFFFFF else 0  # LOG_ENTRY.time_utc is uint32


class FlightLogs:
    """The log directory: the log being written (while armed) and the finished ones.

    Parameters
    ----------
    directory : Path or None
        Where the logs are (None: no logging, an empty list).
    system_id : int
        The source system of the frames written (the autopilot's MAV_SYS_ID).
    clock : callable
        UTC now [s since 1970]; read once per log, at its start.
    """

    def __init__(self, directory: Path | None, system_id: int = 1,
                 clock: Callable[[], float] = time.time) -> None:  # fmt: skip
        self.directory = directory
        self.clock = clock
        self._mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self._out: BinaryIO | None = None
        self.current: Path | None = None  # the log being written
        self._utc0_us = 0  # the open log's start, UTC [us]
        self._t0 = 0.0  # and its sim time [s]
        self._next_flush = 0.0  # wall time [s]
        self._pending: list[tuple[int, Any]] = []  # (stamp [us], message) to write
        self.notes: list[str] = []  # what went wrong writing (said once per log)

    @property
    def recording(self) -> bool:
        return self._out is not None

    # -- the finished logs -------------------------------------------------------
    def _numbered(self) -> list[tuple[int, Path]]:
        if self.directory is None:
            return []
        try:
            names = os.listdir(self.directory)
        except OSError:
            return []
        out = []
        for name in names:
            m = _NAME.match(name)
            if m:
                out.append((int(m.group(1)), self.directory / name))
        return sorted(out)

    def entries(self) -> list[LogFile]:
        """The finished logs, oldest first (the open one is not finished: not listed)."""
        out = []
        for seq, path in self._numbered():
            if path == self.current:
                continue
            try:
                st = path.stat()
            except OSError:
                continue  # removed meanwhile
            if not os.path.isfile(path):
                continue
            out.append(LogFile(path, seq, int(st.st_size), _time_utc(path)))
        return out

    def erase(self) -> int:
        """Remove every finished log (the open one is kept); how many were removed."""
        removed = 0
        for entry in self.entries():
            with contextlib.suppress(OSError):
                entry.path.unlink()
                removed += 1
        return removed

    # -- writing -------------------------------------------------------------------
    def start(self, t_sim: float, keep: int, header: Iterable[Any] = ()) -> Path | None:
        """Open a new log at sim time ``t_sim`` [s] (an arming), first removing the oldest
        so that ``keep`` remain with it; ``header`` messages are written first."""
        if self.directory is None:
            return None
        self.stop()
        numbered = self._numbered()  # every name taken, a log or not
        logs = [path for _seq, path in numbered if path.is_file()]
        for path in logs[: max(0, len(logs) - max(keep, 1) + 1)]:
            with contextlib.suppress(OSError):
                path.unlink()
        seq = numbered[-1][0] + 1 if numbered else 1
        path = self.directory / f"{seq:06d}.tlog"
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._out = path.open("xb", buffering=1 << 16)
        except OSError as exc:
            self.notes.append(f"flight log not written: {exc.strerror or exc}")
            return None
        self.current = path
        self._utc0_us = int(self.clock() * 1e6)
        self._t0 = t_sim
        self.write(header, t_sim)
        self._drain()
        return path

    def write(self, msgs: Iterable[Any], t_sim: float) -> None:
        """Queue messages (built; the runner packs them for its links) stamped at sim
        time ``t_sim`` [s]. They are written at the next :meth:`flush_due` or
        :meth:`stop`, by then packed: a frame is packed once, for the link and the log."""
        if self._out is not None:
            stamp = (self._utc0_us + int((t_sim - self._t0) * 1e6)) & ~3
            self._pending.extend((stamp, m) for m in msgs)

    def _drain(self) -> None:
        out, pending = self._out, self._pending
        if out is None or not pending:
            return
        self._pending = []
        mav, pack = self._mav, _STAMP.pack
        try:
            for stamp, m in pending:
                frame = m.get_msgbuf()  # as the runner packed it (a link's sequence number)
                out.write(pack(stamp) + bytes(frame or m.pack(mav)))  # or packed here
        except OSError as exc:  # a full disk: stop this log, keep what it has, fly on
            self.notes.append(f"flight log stopped: {exc.strerror or exc}")
            self.stop()

    def flush_due(self, wall: float) -> None:
        """Write what is queued and flush it to the operating system, every ``FLUSH_S``
        of wall time [s]."""
        if self._out is None or wall < self._next_flush:
            return
        self._next_flush = wall + FLUSH_S
        self._drain()
        try:
            if self._out is not None:
                self._out.flush()
        except OSError as exc:
            self.notes.append(f"flight log stopped: {exc.strerror or exc}")
            self.stop()

    def stop(self) -> Path | None:
        """Close the open log (flushed and fsynced): at the disarm and at exit."""
        if self._out is None:
            return None
        self._drain()
        out, path = self._out, self.current
        self._out, self.current, self._pending = None, None, []
        if out is None:  # the drain failed and closed it
            return None
        try:
            out.flush()
            os.fsync(out.fileno())
        except OSError as exc:
            self.notes.append(f"flight log not flushed: {exc.strerror or exc}")
        finally:
            with contextlib.suppress(OSError):
                out.close()
        return path
