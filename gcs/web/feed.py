"""What the web view shows, folded from MAVLink messages (no I/O, no Bokeh).

A :class:`Feed` takes every message a pymavlink connection receives (as a
message hook: ``gcs watch --web``, ``gcs fly --web``) or every message of a
tlog (``gcs replay --web``) and keeps, in bounded buffers
(:mod:`gcs.web.buffers`), on the vehicle's clock (seconds since boot):

- the track: LOCAL_POSITION_NED (NED [m]), or GLOBAL_POSITION_INT turned into
  NED about its first fix when the vehicle sends no local position; the
  reference: POSITION_TARGET_LOCAL_NED;
- P and Psi: DEBUG_VECT ``SUP`` (every control step) when the link carries
  it, else NAMED_VALUE_FLOAT ``P``/``Psi`` (10 Hz); the law in charge
  (NAMED_VALUE_FLOAT ``law``: 0 Euler, 1 geometric) as runs;
- the switch events (STATUSTEXT ``warning``/``switch``/``switch_back t=..``),
  placed at their flight time when ``SUP`` gave the flight clock's offset,
  else when they arrived; every other STATUSTEXT as a message (severity
  WARNING or worse flagged: the failsafes);
- the status: HEARTBEAT (mode, armed; the first vehicle's heartbeat picks the
  system id followed, as ``gcs watch`` follows the one it connected to),
  MISSION_CURRENT, BATTERY_STATUS, NAMED_VALUE_FLOAT ``tier`` and ``E_J``; the
  thresholds from PARAM_VALUE ``SW_*`` when the link or log holds them, else
  the defaults.

A reader (a page) asks :meth:`Feed.delta` with its cursors for what changed.
All methods are thread-safe: the link thread adds while the server reads.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from gcs.commands import armed, mode_name
from gcs.flightlog import FlightRecord
from gcs.flightlog import _name as _text
from gcs.web.buffers import START, Cursor, Envelope, Rows, Runs, Sampled
from mavcontract.streams import LAW_CODES, SUPERVISOR_VECT, law_name, parse_event, tier_name

__all__ = ["Feed", "Thresholds", "law_runs_of_events"]

M = mavutil.mavlink
CAPACITY = 4000  # rows per series: a 10-minute flight decimates once or twice
BUCKET_S = 0.1  # the finest bucket: the 10 Hz of the switch telemetry
RESTART_S = 1.0  # the vehicle clock going back by more than this: a new boot, start over
MESSAGES_KEPT = 200


@dataclass(frozen=True)
class Thresholds:
    """The switching thresholds drawn on the page, and where they came from."""

    p_th: float
    p_back: float  # hysteresis * p_th: the switch back is below it
    psi_medium: float
    psi_high: float
    source: str  # "vehicle" (PARAM_VALUE SW_*) or "defaults"


def _thresholds(params: dict[str, tuple[float, int]]) -> Thresholds:
    """From the PARAM_VALUE SW_* heard (decoded as ``gcs replay`` does), else the defaults."""
    if params:
        from gcs.replay import logged_params

        prm, _variant, from_log = logged_params(FlightRecord(params=dict(params)))
    else:
        from mavcontract.presets import get_preset

        prm, from_log = get_preset("paper").supervisor, False
    return Thresholds(prm.p_th, prm.hysteresis * prm.p_th, prm.psi_medium, prm.psi_high,
                      "vehicle" if from_log else "defaults")  # fmt: skip


def law_runs_of_events(
    events: list[tuple[float, str, str]], t0: float, t1: float, first_law: float = 0.0
) -> list[tuple[float, float, float]]:
    """Runs (start, end, law) from t0 to t1 that events (t, kind, text) imply: a
    switch or switch-back hands over to the law its text ends with."""
    runs: list[tuple[float, float, float]] = []
    start, law = t0, first_law
    for t, kind, text in sorted(events):
        if kind not in ("switch", "switch_back"):
            continue
        event = parse_event(text)
        new = LAW_CODES[event.law] if event is not None else 1.0 - law
        if new != law and t >= start:
            runs.append((start, t, law))
            start, law = t, new
    runs.append((start, max(start, t1), law))
    return runs


class Feed:
    """The page's data; :meth:`add` is a pymavlink message hook as well."""

    def __init__(self, missing: str = "-", capacity: int = CAPACITY) -> None:
        self.missing = missing  # shown for a value not heard (replay: "not in log")
        self.capacity = capacity
        self._lock = threading.Lock()
        self._reset()

    def _reset(self) -> None:
        cap = self.capacity
        self.track = Sampled(("t", "north", "east", "up"), cap, BUCKET_S)
        self.reference = Sampled(("t", "north", "east", "up"), cap, BUCKET_S)
        self.p = Envelope("P", cap, BUCKET_S)
        self.psi = Envelope("Psi", cap, BUCKET_S)
        self.law = Runs(cap)
        self.events = Rows(("t", "kind", "text"), cap)
        self.what_if = Rows(("t", "kind", "text"), cap)
        self.what_if_law = Rows(("start", "end", "value"), cap)
        self.messages: deque[tuple[float, int, str]] = deque(maxlen=MESSAGES_KEPT)
        self.status: dict[str, str] = {}
        self.params: dict[str, tuple[float, int]] = {}
        self.thresholds = _thresholds({})
        # bumped by every change of status, messages or thresholds (and by a start over)
        self.version = getattr(self, "version", 0) + 1
        self.now_s = -math.inf  # the latest vehicle time heard [s]
        self.flight_offset_s: float | None = None  # vehicle time - flight time (SUP)
        self.have_local = False
        self.have_sup = False
        self.origin: tuple[float, float, float] | None = None  # first fix (GLOBAL fallback)
        self.count = getattr(self, "count", 0)  # messages taken, over every start over
        self.system: int | None = getattr(self, "system", None)  # the vehicle's system id

    # -- input ------------------------------------------------------------------
    def __call__(self, _conn: Any, m: Any) -> None:
        """As a pymavlink message hook."""
        self.add(m)

    def add(self, m: Any) -> None:
        """Fold one message in (anything unknown or malformed is ignored)."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            return
        with self._lock:
            if self.system is not None and m.get_srcSystem() != self.system:
                return  # another vehicle, or a ground station, on the same link or log
            self.count += 1
            try:
                self._add(kind, m)
            except (AttributeError, TypeError, ValueError):
                return  # a message without the fields its type should have

    def _clock(self, t: float) -> bool:
        """Advance the vehicle clock to ``t`` [s]; a jump back starts over. False: bad time."""
        if not math.isfinite(t):
            return False
        if t < self.now_s - RESTART_S:
            status, missing = dict(self.status), self.missing
            self._reset()
            self.status, self.missing = status, missing
        self.now_s = max(self.now_s, t)
        return True

    def _add(self, kind: str, m: Any) -> None:
        if kind == "NAMED_VALUE_FLOAT":
            t, name, v = m.time_boot_ms / 1e3, _text(m.name), float(m.value)
            if not self._clock(t):
                return
            if name == "P" and not self.have_sup:
                self.p.add(t, v)
            elif name == "Psi" and not self.have_sup:
                self.psi.add(t, v)
            elif name == "law":
                self.law.add(t, v)
                self._set("law", law_name(v))
            elif name == "tier":
                self._set("tier", tier_name(v))
            elif name == "E_J":
                self._set("energy", f"{v / 1e3:.2f} kJ")
        elif kind == "DEBUG_VECT" and _text(m.name) == SUPERVISOR_VECT:
            t = m.time_usec * 1e-6
            if not self._clock(t):
                return
            if not self.have_sup:  # from now on the per-step indices, not the 10 Hz ones
                self.have_sup = True
                self.p.flush()
                self.psi.flush()
            self.p.add(t, float(m.x))
            self.psi.add(t, float(m.y))
            self.flight_offset_s = t - float(m.z)
        elif kind == "LOCAL_POSITION_NED":
            t = m.time_boot_ms / 1e3
            if self._clock(t):
                self.have_local = True
                self.track.add((t, float(m.x), float(m.y), -float(m.z)))
        elif kind == "POSITION_TARGET_LOCAL_NED":
            t = m.time_boot_ms / 1e3
            if self._clock(t):
                self.reference.add((t, float(m.x), float(m.y), -float(m.z)))
        elif kind == "GLOBAL_POSITION_INT":
            self._global(m)
        elif kind == "STATUSTEXT":
            self._statustext(_text(m.text), int(m.severity))
        elif kind == "HEARTBEAT":
            if m.type == M.MAV_TYPE_GCS or m.autopilot == M.MAV_AUTOPILOT_INVALID:
                return
            self.system = m.get_srcSystem()  # the first vehicle heard is the one shown
            self._set("mode", mode_name(m))
            self._set("armed", "yes" if armed(m) else "no")
        elif kind == "MISSION_CURRENT":
            total = getattr(m, "total", 0)
            self._set("mission item", f"{m.seq}" + (f" of {total}" if total else ""))
        elif kind == "BATTERY_STATUS":
            parts = []
            if m.battery_remaining >= 0:
                parts.append(f"{m.battery_remaining} %")
            if m.voltages[0] != 65535:
                parts.append(f"{m.voltages[0] / 1e3:.2f} V")
            self._set("battery", ", ".join(parts) or self.missing)
        elif kind == "PARAM_VALUE":
            name = _text(m.param_id)
            if name.startswith("SW_"):
                self.params[name] = (float(m.param_value), int(m.param_type))
                new = _thresholds(self.params)
                if new != self.thresholds:
                    self.thresholds = new
                    self.version += 1

    def _global(self, m: Any) -> None:
        t = m.time_boot_ms / 1e3
        if not self._clock(t):
            return
        lat, lon, up = m.lat * 1e-7, m.lon * 1e-7, m.relative_alt / 1e3
        self._set("position", f"{lat:.6f}, {lon:.6f}, {round(up, 1) + 0.0:.1f} m up")
        if self.have_local or not (abs(lat) <= 90 and abs(lon) <= 180):
            return
        import pymap3d

        if self.origin is None:
            self.origin = (lat, lon, m.alt / 1e3)
        n, e, _d = pymap3d.geodetic2ned(lat, lon, m.alt / 1e3, *self.origin)
        self.track.add((t, float(n), float(e), up))

    def _statustext(self, text: str, severity: int) -> None:
        event = parse_event(text)
        if event is not None:
            offset = self.flight_offset_s
            t = event.t + offset if offset is not None else self.now_s
            if math.isfinite(t):
                self.events.rows.append((t, event.kind, text))
                if len(self.events.rows) > self.capacity:
                    self.events._replace(self.events.rows[len(self.events.rows) // 2 :])
            return
        self.messages.append((self.now_s, severity, text))
        self.version += 1

    def _set(self, key: str, text: str) -> None:
        if self.status.get(key) != text:
            self.status[key] = text
            self.version += 1

    def finish(self) -> None:
        """Close the open buckets (the end of a log)."""
        with self._lock:
            self.p.flush()
            self.psi.flush()

    def set_what_if(self, texts: list[str], label: str) -> None:
        """Overlay the events a re-decision gave (``gcs replay --what-if``): event texts
        with flight times, placed with the flight clock's offset."""
        with self._lock:
            offset = self.flight_offset_s or 0.0
            rows = []
            for text in texts:
                if (event := parse_event(text)) is not None:
                    rows.append((event.t + offset, event.kind, text))
            self.what_if._replace(rows)
            first = self.law.rows[0] if self.law.rows else None
            t0 = first[0] if first else (rows[0][0] if rows else 0.0)
            t1 = max(self.now_s, t0)
            law0 = first[2] if first else 0.0
            self.what_if_law._replace(law_runs_of_events(rows, t0, t1, law0))
            self.status["what-if"] = label
            self.version += 1

    # -- output -----------------------------------------------------------------
    def series(self) -> dict[str, Rows]:
        """Every buffer by the name a page knows it by."""
        return {"track": self.track, "reference": self.reference, "p": self.p,
                "psi": self.psi, "law": self.law, "events": self.events,
                "what_if": self.what_if, "what_if_law": self.what_if_law}  # fmt: skip

    def delta(
        self, cursors: dict[str, Cursor], version: int
    ) -> tuple[dict[str, tuple[bool, dict[str, list[Any]]]], dict[str, Any] | None]:
        """What changed since ``cursors`` (updated in place; a missing one: everything) and
        the status, messages and thresholds if ``version`` is not the current one."""
        out: dict[str, tuple[bool, dict[str, list[Any]]]] = {}
        with self._lock:
            for name, buf in self.series().items():
                cur, replace, rows = buf.delta(cursors.get(name, START))
                cursors[name] = cur
                if replace or rows:
                    out[name] = (replace, buf.columns(rows))
            info = None
            if version != self.version:
                info = {"version": self.version, "status": dict(self.status),
                        "messages": list(self.messages), "thresholds": self.thresholds,
                        "now_s": self.now_s, "messages_total": self.count}  # fmt: skip
        return out, info
