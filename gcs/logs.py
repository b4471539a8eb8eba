"""Log download as a client: the vehicle's flight logs over LOG_REQUEST_LIST / LOG_ENTRY,
LOG_REQUEST_DATA / LOG_DATA, LOG_REQUEST_END (``gcs log list``, ``gcs log download``).

Works with any vehicle that serves them (ours serves tlogs, ``autopilot.link.logs``;
PX4 ULogs, ArduPilot DataFlash logs: the bytes are saved as they come).

Listing asks for every log (0 .. 0xFFFF) and collects LOG_ENTRY until it has
``num_logs`` of them, asking again for the missing ids after ``RETRY_S`` of
silence. Downloading asks for the whole log, keeps every LOG_DATA by its
offset, and after ``RETRY_S`` of silence asks again for the first gap (as
MAVProxy and MAVSDK do); it ends when every byte of the listed size has come,
then sends LOG_REQUEST_END. The file is written to ``NAME.part`` and renamed
when whole, so a file of the final name is always a complete log.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from gcs.link import LinkError, target

__all__ = ["CHUNK", "LogEntry", "download_log", "list_logs", "log_file_name"]

M = mavutil.mavlink
CHUNK = 90  # bytes of one LOG_DATA
RETRY_S = 0.5  # silence after which what is missing is asked for again
ALL_LOGS = 0xFFFF
ALL_BYTES = 0xFFFFFFFF


@dataclass(frozen=True)
class LogEntry:
    """One log the vehicle has: id, size [bytes], start (UTC, s since 1970; 0 unknown)."""

    id: int
    size: int
    time_utc: int

    @property
    def when(self) -> str:
        if self.time_utc <= 0:
            return "time unknown"
        return time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(self.time_utc))


def log_file_name(entry: LogEntry, ext: str = ".tlog") -> str:
    """``log_<id>_<UTC start>.tlog`` (ours are tlogs; ``ext`` for other vehicles' logs)."""
    stamp = time.strftime("%Y-%m-%dT%H-%M-%SZ", time.gmtime(max(entry.time_utc, 0)))
    return f"log_{entry.id}_{stamp}{ext}"


def list_logs(conn: Any, timeout_s: float = 10.0) -> list[LogEntry]:
    """Every log the vehicle lists, by id; raises :class:`LinkError` if it never answers."""
    sysid, comp = target(conn)
    entries: dict[int, LogEntry] = {}
    total: int | None = None
    conn.mav.log_request_list_send(sysid, comp, 0, ALL_LOGS)
    last = time.monotonic()
    while total is None or len(entries) < total:
        m = conn.recv_match(type="LOG_ENTRY", blocking=True, timeout=RETRY_S)
        now = time.monotonic()
        if m is None:
            if now - last > timeout_s:
                raise LinkError(f"log list: no LOG_ENTRY for {timeout_s:g} s "
                                "(does the vehicle serve logs?)")  # fmt: skip
            missing = [i for i in range(total or 1) if i not in entries]
            conn.mav.log_request_list_send(sysid, comp, missing[0], missing[-1])
            continue
        last = now
        if m.num_logs == 0:
            return []
        total = int(m.num_logs)
        if m.id < total:
            entries[int(m.id)] = LogEntry(int(m.id), int(m.size), int(m.time_utc))
    conn.mav.log_request_end_send(sysid, comp)
    return [entries[i] for i in sorted(entries)]


def download_log(
    conn: Any, entry: LogEntry, path: Path, timeout_s: float = 10.0,
    progress: Callable[[int], None] | None = None,
) -> int:  # fmt: skip
    """Download ``entry`` into ``path`` (via ``path.part``); ``progress(n)`` is told every
    ``n`` new bytes. Returns the size; raises :class:`LinkError` if the vehicle goes silent
    for ``timeout_s`` before the log is whole."""
    sysid, comp = target(conn)
    size = entry.size
    data = bytearray(size)
    have = bytearray((size + CHUNK - 1) // CHUNK)  # 1 per 90-byte block received
    got = 0
    part = path.with_name(path.name + ".part")
    conn.mav.log_request_data_send(sysid, comp, entry.id, 0, ALL_BYTES)
    last = time.monotonic()
    while got < size:
        m = conn.recv_match(type="LOG_DATA", blocking=True, timeout=RETRY_S)
        now = time.monotonic()
        if m is None or m.id != entry.id:
            if now - last > timeout_s:
                raise LinkError(f"log {entry.id}: no data for {timeout_s:g} s "
                                f"({got} of {size} bytes came)")  # fmt: skip
            if m is None:  # ask again for the first gap (to the end if nothing came after)
                first = have.index(0)
                after = have.find(1, first)
                count = ALL_BYTES if after < 0 else (after - first) * CHUNK
                conn.mav.log_request_data_send(sysid, comp, entry.id, first * CHUNK, count)
            continue
        last = now
        block, rest = divmod(int(m.ofs), CHUNK)
        if rest or block >= len(have) or have[block]:
            continue  # not on a block (another client's request), past the end, a repeat
        n = min(CHUNK, size - m.ofs)  # a block is whole: 90 bytes, or the rest of the log
        chunk = bytes(m.data[:n])
        if m.count != n or len(chunk) != n:
            continue  # the end marker, or not one whole block
        data[m.ofs : m.ofs + n] = chunk
        have[block] = 1
        got += n
        if progress is not None:
            progress(n)
    conn.mav.log_request_end_send(sysid, comp)
    path.parent.mkdir(parents=True, exist_ok=True)
    with part.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    part.replace(path)
    return size
