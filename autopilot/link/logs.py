"""Log download over MAVLink: the autopilot's flight logs (:mod:`autopilot.flightlogs`)
to any ground station, as PX4's MAVLink log handler serves its ULogs.

What a client sends and gets (MAVLink common messages 117-122):

- LOG_REQUEST_LIST(start, end): one LOG_ENTRY per log with ``start <= id <=
  end`` (``end`` 0xFFFF: up to the last). Ids are 0 .. num_logs - 1, oldest
  first, as PX4 numbers them (MAVSDK's LogFiles needs exactly that; MAVProxy
  prints what it gets). ``time_utc`` is the log's start [s since 1970],
  ``size`` its bytes, ``num_logs`` the count, ``last_log_num`` the highest
  id. No logs: one LOG_ENTRY with id 0 and num_logs 0 (the MAVLink rule).
  A range past the last log is clamped to it, as PX4 does, so a request is
  always answered.
- LOG_REQUEST_DATA(id, ofs, count): LOG_DATA of up to 90 bytes each, from
  ``ofs`` on, ``ofs`` growing by 90, until ``count`` bytes or the end of the
  log. A request that yields nothing (``ofs`` at or past the end, ``count``
  0) gets one LOG_DATA with count 0 at ``ofs``, the "end of log" of the
  MAVLink definition, and so does one that asked past the end once the last
  chunk was a whole 90 bytes (MAVProxy ends a download on a short or empty
  chunk). An id not in the list is ignored (PX4 does the same; the client's
  list is stale). A new request replaces the one under way (clients ask again
  for what they lost).
- LOG_REQUEST_END: the transfer and the listing stop (a new LOG_REQUEST_LIST
  stops a transfer too).
- LOG_ERASE: every finished log is removed (the one being written stays); the
  next list says none.

Ids refer to the list of the last LOG_REQUEST_LIST (a fresh one if there was
none) until LOG_REQUEST_END or LOG_ERASE, as in PX4. The log being written
(armed) is not listed: its size still changes. Requests are served while
armed too, as PX4 does (ArduPilot refuses them): the pacing bounds their cost.

Pacing: LOG_ENTRY and LOG_DATA leave ``LOG_BURST`` at a time, one burst every
``LOG_BURST_S`` of wall time (at most 3200 messages, 288 kB of log, a
second), so a download never floods the link or starves the control loop.

No sockets and no clock (sans-I/O, as :class:`autopilot.link.gcs.GcsLink`):
:meth:`LogServer.handle` takes a message, its sender and the wall time,
:meth:`LogServer.tick` sends what is due; both return ``(peer, message)``.
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass
from typing import Any, BinaryIO, Protocol

from autopilot.flightlogs import LogFile
from mavcontract.udp import mavlink

__all__ = [
    "CHUNK",
    "LOG_BURST",
    "LOG_BURST_S",
    "LOG_REQUESTS",
    "LogServer",
    "LogStore",
    "param_values",
]

M = mavlink
_ENC = M.MAVLink(None)
CHUNK = 90  # bytes in one LOG_DATA (the field's size)
LOG_BURST = 32  # LOG_ENTRY/LOG_DATA messages per burst
LOG_BURST_S = 0.01  # wall seconds between bursts
LOG_REQUESTS = ("LOG_REQUEST_LIST", "LOG_REQUEST_DATA", "LOG_REQUEST_END", "LOG_ERASE")
Out = list[tuple[Any, Any]]


class LogStore(Protocol):
    """Where the logs are (:class:`autopilot.flightlogs.FlightLogs`)."""

    def entries(self) -> list[LogFile]:
        """The finished logs, oldest first."""
        ...

    def erase(self) -> int:
        """Remove every finished log."""
        ...


@dataclass
class _Listing:
    peer: Any
    next_id: int
    last_id: int


@dataclass
class _Transfer:
    peer: Any
    log_id: int
    file: BinaryIO | None  # None: the log went away (answered as empty)
    ofs: int  # the next byte to send
    end: int  # one past the last byte to send (within the log)
    past_end: bool  # the request asked beyond the end of the log


class LogServer:
    """The log-download protocol of one autopilot over its log store."""

    def __init__(self, store: LogStore, system_id: int = 1) -> None:
        self.store = store
        self.system_id = system_id
        self._snapshot: list[LogFile] | None = None
        self._listing: _Listing | None = None
        self._transfer: _Transfer | None = None
        self._open: tuple[int, BinaryIO] | None = None  # (id, file) kept for re-requests
        self._next_wall = -math.inf

    # -- state -----------------------------------------------------------------
    @property
    def busy(self) -> bool:
        """Whether a listing or a transfer is under way."""
        return self._listing is not None or self._transfer is not None

    def next_wake(self) -> float:
        """Wall time [s] :meth:`tick` next has something to send (inf: nothing)."""
        return self._next_wall if self.busy else math.inf

    def close(self) -> None:
        """Stop everything and close the file (the autopilot exits)."""
        self._end()

    # -- incoming ----------------------------------------------------------------
    def handle(self, m: Any, peer: Any, wall: float) -> Out:
        """Take one LOG_* request from ``peer``; the first burst if one is due."""
        if getattr(m, "target_system", 0) not in (0, self.system_id):
            return []  # for another vehicle
        kind = m.get_type()
        if kind == "LOG_REQUEST_LIST":
            self._request_list(int(m.start), int(m.end), peer)
        elif kind == "LOG_REQUEST_DATA":
            self._request_data(int(m.id), int(m.ofs), int(m.count), peer)
        elif kind == "LOG_REQUEST_END":
            self._end()
        elif kind == "LOG_ERASE":
            self._end()
            self.store.erase()
        return self.tick(wall)

    def _entries(self) -> list[LogFile]:
        if self._snapshot is None:
            self._snapshot = self.store.entries()
        return self._snapshot

    def _request_list(self, start: int, end: int, peer: Any) -> None:
        self._close_file()
        self._transfer = None  # a transfer under way stops (as in PX4): the ids may move
        self._snapshot = None  # a new list: the logs as they are now (the ids may move)
        n = len(self._entries())
        if n == 0:
            self._listing = _Listing(peer, 0, -1)  # "no logs": one empty entry
            return
        first = min(start, n - 1)
        self._listing = _Listing(peer, first, max(first, min(end, n - 1)))

    def _request_data(self, log_id: int, ofs: int, count: int, peer: Any) -> None:
        entries = self._entries()
        if not 0 <= log_id < len(entries):
            return  # no such log in the list the client has
        f: BinaryIO | None
        if self._open is not None and self._open[0] == log_id:
            f = self._open[1]  # the same log again: a re-request of what was lost
        else:
            self._close_file()
            try:
                f = entries[log_id].path.open("rb")
                self._open = (log_id, f)
            except OSError:
                f = None  # removed meanwhile
        size = entries[log_id].size if f is not None else 0
        end = max(min(ofs, size), min(size, ofs + count))
        self._transfer = _Transfer(peer, log_id, f, ofs, end, ofs + count > size)

    def _close_file(self) -> None:
        if self._open is not None:
            with contextlib.suppress(OSError):
                self._open[1].close()
            self._open = None

    def _end(self) -> None:
        self._close_file()
        self._transfer = None
        self._listing = None
        self._snapshot = None

    # -- timed ---------------------------------------------------------------------
    def tick(self, wall: float) -> Out:
        """One burst of LOG_ENTRY / LOG_DATA, if one is due at ``wall`` [s]."""
        if not self.busy or wall < self._next_wall:
            return []
        self._next_wall = wall + LOG_BURST_S
        out: Out = []
        budget = LOG_BURST
        while budget > 0 and self._listing is not None:
            out.append(self._next_entry())
            budget -= 1
        while budget > 0 and self._transfer is not None:
            out.append(self._next_data())
            budget -= 1
        return out

    def _next_entry(self) -> tuple[Any, Any]:
        lst = self._listing
        assert lst is not None
        entries = self._entries()
        n = len(entries)
        if lst.last_id < 0 or n == 0:
            self._listing = None
            return lst.peer, _ENC.log_entry_encode(0, 0, 0, 0, 0)
        e = entries[lst.next_id]
        msg = _ENC.log_entry_encode(lst.next_id, n, n - 1, e.time_utc, e.size & 0xFFFFFFFF)
        lst.next_id += 1
        if lst.next_id > lst.last_id:
            self._listing = None
        return lst.peer, msg

    def _next_data(self) -> tuple[Any, Any]:
        t = self._transfer
        assert t is not None
        data = b""
        if t.file is not None and t.ofs < t.end:
            try:
                if t.file.tell() != t.ofs:
                    t.file.seek(t.ofs)
                data = t.file.read(min(CHUNK, t.end - t.ofs))
            except (OSError, ValueError):  # ValueError: closed
                data = b""
        msg = _ENC.log_data_encode(t.log_id, t.ofs, len(data), data.ljust(CHUNK, b"\0"))
        t.ofs += len(data)
        # done: the end of what was asked, unless that ran past the log's end on a
        # whole chunk (one more, empty, says "end of log"); nothing read: that was it
        if not data or (t.ofs >= t.end and not (t.past_end and len(data) == CHUNK)):
            self._transfer = None
        return t.peer, msg


def param_values(params: Any) -> list[Any]:
    """A PARAM_VALUE of every parameter of a :class:`~autopilot.parameters.ParameterStore`
    (a log's header: the values flown)."""
    out = []
    for i, name in enumerate(params.names):
        value, ptype = params.encode(name)
        out.append(_ENC.param_value_encode(name.encode(), value, ptype, params.count, i))
    return out
