"""Bounded, decimating time series for the web view (no I/O, no Bokeh).

Each buffer holds rows ``(t, value...)`` in time order, ``t`` in vehicle
seconds. Rows are only appended until the buffer is full; then it decimates
(the bucket width doubles and the rows are bucketed again) and starts a new
*generation* (a number no other buffer had). A reader keeps a cursor ``(generation, rows seen)``:
:meth:`Rows.delta` gives either the rows appended since (to stream) or, after
a decimation or a change in place, all rows (to replace). So a page that was
closed and reopened, or fell behind, catches up from the buffer, and no
buffer ever holds more than its capacity, however long the flight.

- :class:`Envelope`: a scalar (P, Psi) bucketed by time, keeping each bucket's
  minimum and maximum in time order: a threshold crossing shorter than a
  bucket still shows.
- :class:`Sampled`: a vector (position, reference) keeping each bucket's
  first row.
- :class:`Runs`: a discrete value (the law in charge) as runs
  ``(t_start, t_end, value)``.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from typing import Any

__all__ = ["Cursor", "Envelope", "Rows", "Runs", "Sampled"]

Row = tuple[Any, ...]
Cursor = tuple[int, int]  # (generation, rows seen)
START: Cursor = (-1, 0)  # a reader that has seen nothing
#: generations are unique across buffers, so a buffer made anew (a new flight) is never
#: mistaken for the one a reader followed
_GENERATIONS = itertools.count()


class Rows:
    """Rows appended in order between generations; ``names`` name the columns."""

    def __init__(self, names: Sequence[str], capacity: int) -> None:
        if capacity < 4:
            raise ValueError("capacity must be at least 4 rows")
        self.names = tuple(names)
        self.capacity = capacity
        self.rows: list[Row] = []
        self.generation = next(_GENERATIONS)

    def _replace(self, rows: list[Row]) -> None:
        self.rows = rows
        self.generation = next(_GENERATIONS)

    def clear(self) -> None:
        self._replace([])

    def delta(self, cursor: Cursor) -> tuple[Cursor, bool, list[Row]]:
        """(new cursor, whether the reader must replace what it has, the rows)."""
        gen, seen = cursor
        if gen != self.generation or seen > len(self.rows):
            return (self.generation, len(self.rows)), True, list(self.rows)
        return (gen, len(self.rows)), False, self.rows[seen:]

    def columns(self, rows: list[Row]) -> dict[str, list[float]]:
        """``rows`` as {column name: values} (what a Bokeh ColumnDataSource takes)."""
        return {name: [r[i] for r in rows] for i, name in enumerate(self.names)}


def _bucket(t: float, width: float) -> int:
    return math.floor(t / width)


class Sampled(Rows):
    """The first row of each ``width`` [s] bucket of time."""

    def __init__(self, names: Sequence[str], capacity: int, width_s: float) -> None:
        super().__init__(names, capacity)
        self.width_s = width_s

    def add(self, row: Row) -> None:
        if not all(math.isfinite(v) for v in row):
            return
        if self.rows and _bucket(row[0], self.width_s) <= _bucket(self.rows[-1][0], self.width_s):
            return  # same bucket as the last row, or back in time
        self.rows.append(row)
        while len(self.rows) >= self.capacity:
            self.width_s *= 2.0
            kept: list[Row] = []
            for r in self.rows:
                if not kept or _bucket(r[0], self.width_s) > _bucket(kept[-1][0], self.width_s):
                    kept.append(r)
            self._replace(kept)


class Envelope(Rows):
    """A scalar ``(t, v)``: each ``width`` [s] bucket's minimum and maximum, in time order.

    A bucket's rows are appended when a sample of a later bucket arrives
    (or on :meth:`flush`), so appended rows never change.
    """

    def __init__(self, name: str, capacity: int, width_s: float) -> None:
        super().__init__(("t", name), capacity)
        self.width_s = width_s
        self._open: tuple[int, Row, Row] | None = None  # bucket, its min row, its max row

    def add(self, t: float, v: float) -> None:
        if not (math.isfinite(t) and math.isfinite(v)):
            return
        k, row = _bucket(t, self.width_s), (t, v)
        if self._open is None:
            if self.rows and k <= _bucket(self.rows[-1][0], self.width_s):
                return
            self._open = (k, row, row)
            return
        kb, lo, hi = self._open
        if k == kb:
            self._open = (kb, row if v < lo[1] else lo, row if v > hi[1] else hi)
        elif k > kb:
            self.flush()  # may decimate: the bucket of t at the new width
            self._open = (_bucket(t, self.width_s), row, row)

    def flush(self) -> None:
        """Append the open bucket's rows."""
        if self._open is None:
            return
        _, lo, hi = self._open
        self._open = None
        self.rows.extend(sorted({lo, hi}))
        if len(self.rows) >= self.capacity:
            self._decimate()

    def _decimate(self) -> None:
        while len(self.rows) >= self.capacity:
            self.width_s *= 2.0
            kept: list[Row] = []
            k_last, lo, hi = None, (0.0, 0.0), (0.0, 0.0)
            for r in self.rows:
                k = _bucket(r[0], self.width_s)
                if k != k_last:
                    if k_last is not None:
                        kept.extend(sorted({lo, hi}))
                    k_last, lo, hi = k, r, r
                else:
                    lo = r if r[1] < lo[1] else lo
                    hi = r if r[1] > hi[1] else hi
            if k_last is not None:
                kept.extend(sorted({lo, hi}))
            self._replace(kept)


class Runs(Rows):
    """A discrete value as runs ``(t_start, t_end, value)``; at most ``capacity`` runs
    (the oldest half dropped past that)."""

    def __init__(self, capacity: int) -> None:
        super().__init__(("start", "end", "value"), capacity)

    def add(self, t: float, value: float) -> None:
        if not (math.isfinite(t) and math.isfinite(value)):
            return
        if self.rows and t < self.rows[-1][1]:
            return  # back in time
        if self.rows and self.rows[-1][2] == value:
            start = self.rows[-1][0]
            self.rows[-1] = (start, t, value)
            self.generation = next(_GENERATIONS)  # changed in place: readers replace (runs are few)
            return
        if self.rows:  # the previous run lasts until this one starts
            start, _, old = self.rows[-1]
            self.rows[-1] = (start, t, old)
            self.generation = next(_GENERATIONS)
        self.rows.append((t, t, value))
        if len(self.rows) > self.capacity:
            self._replace(self.rows[len(self.rows) // 2 :])
