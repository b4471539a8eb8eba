"""When each telemetry stream is next due, in the autopilot's sim time.

A ground station sets a stream's interval with SET_MESSAGE_INTERVAL (PX4's
``mavlink`` module keeps one per message the same way). A stream is due at
sim time ``t`` once ``t`` has reached its next send time; it is then sent
and its next time moves on by one interval, or to ``t + interval`` if it had
fallen more than an interval behind (no catch-up bursts).

The streams due are kept in a heap, so a step visits only the streams that
are due (with ``gcs fly``'s supervisor vector at every control step, one of
seventeen) and not every stream the link knows. Streams due at the same step
are returned in the order of the table the schedule was made from, so the
bytes a ground station receives do not depend on how they were scheduled.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Mapping

__all__ = ["StreamSchedule"]

#: a stream is due when ``t`` is this close below its send time [s] (float sums of intervals)
SLACK_S = 1e-9


class StreamSchedule:
    """Intervals [s of sim time] by MAVLink message id (<= 0: off) and their send times.

    ``intervals`` keeps the order of ``defaults``; only ids in ``defaults`` are
    ever scheduled (the link refuses others before it calls :meth:`set_interval`).
    """

    def __init__(self, defaults: Mapping[int, float]) -> None:
        self.intervals = dict(defaults)
        self._order = {msg_id: k for k, msg_id in enumerate(defaults)}
        self._next: dict[int, float] = {}  # next send time [s]; absent: due from t = 0
        self._heap: list[tuple[float, int, int]] = []  # (send time, table order, id)
        self._rebuild()

    @property
    def next_due(self) -> float:
        """Sim time [s] the earliest stream is due (inf: every stream is off)."""
        return self._heap[0][0] if self._heap else math.inf

    def set_interval(self, msg_id: int, interval_s: float) -> None:
        """A new interval for ``msg_id``; it is next due at once."""
        self.intervals[msg_id] = interval_s
        self._next.pop(msg_id, None)
        self._rebuild()

    def send_now(self, msg_id: int) -> None:
        """Make ``msg_id`` (if it is on) due at the next :meth:`take_due`, and then one
        interval after that step."""
        if self.intervals.get(msg_id, 0.0) > 0:
            self._next[msg_id] = -math.inf
            self._rebuild()

    def take_due(self, t: float) -> list[int]:
        """The ids due at sim time ``t`` [s], in table order; each moves on to its next time."""
        heap = self._heap
        if not heap or t + SLACK_S < heap[0][0]:
            return []
        due: list[tuple[float, int, int]] = []
        while heap and not t + SLACK_S < heap[0][0]:
            due.append(heapq.heappop(heap))
        due.sort(key=lambda entry: entry[1])
        ids = []
        for when, order, msg_id in due:
            interval = self.intervals[msg_id]
            nxt = max(when + interval, t) if when > -math.inf else t + interval
            self._next[msg_id] = nxt
            heapq.heappush(heap, (nxt, order, msg_id))
            ids.append(msg_id)
        return ids

    def _rebuild(self) -> None:
        self._heap = [
            (self._next.get(msg_id, 0.0), self._order[msg_id], msg_id)
            for msg_id, interval in self.intervals.items()
            if interval > 0
        ]
        heapq.heapify(self._heap)
