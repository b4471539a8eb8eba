"""What one flight's telemetry says: switch events and the flight summary.

The same :class:`FlightRecord` is fed live by ``gcs fly`` (every message the
link brings in) and offline by ``gcs replay`` (every message of a tlog), so
both print the same event lines and compute RMSE and energy by the same code.

What it reads (see ``autopilot.link.gcs`` for what our vehicle streams):

- STATUSTEXT switch events (``warning``/``switch``/``switch_back t=...``);
- MISSION_ITEM_REACHED (items reached), GLOBAL_POSITION_INT (relative altitude);
- LOCAL_POSITION_NED (the position the vehicle reports, its estimate) and
  POSITION_TARGET_LOCAL_NED (the reference it flew): RMSE pairs each position
  with the reference linearly interpolated to its time stamp, over the span the
  reference was streamed (flight), in vehicle time (``time_boot_ms``);
- NAMED_VALUE_FLOAT ``E_J``: rotor energy since arming [J], which the vehicle
  resets at each arming and holds once disarmed; with the autopilot's
  HEARTBEAT armed flag it gives the energy since the log's first arming: the
  sum over the armings in the log of each one's last ``E_J`` ("not in log" if
  the log holds no arming: an idle log, or one that began mid-flight, would
  otherwise report energy left over from a flight it never saw);
  ``P``, ``Psi``, ``law`` (10 Hz); DEBUG_VECT ``SUP``: P, Psi and the
  supervisor's flight time on every control step (``gcs replay --what-if``);
- PARAM_VALUE of the supervisor parameters (``SW_*``), if the log holds them
  (raw: integers travel bytewise, ``mavcontract.presets.ParamSpec.decode`` reads them).

Anything a log lacks (a MAVProxy or QGC log of another vehicle) is ``None``:
printed as "not in log", ``null`` in JSON.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mavcontract.streams import SUPERVISOR_VECT, parse_event
from sim.metrics import rmse

__all__ = ["FlightRecord", "event_line", "is_switch_event"]

NOT_IN_LOG = "not in log"


def is_switch_event(text: str) -> bool:
    """Whether a STATUSTEXT is one of our supervisor's events."""
    return parse_event(text) is not None


def event_line(text: str) -> str:
    """How a switch event is shown (live by ``gcs fly``, offline by ``gcs replay``)."""
    return f"event: {text}"


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


@dataclass
class FlightRecord:
    """Accumulates a flight's messages; :meth:`summary` gives its numbers."""

    events: list[str] = field(default_factory=list)
    reached: list[int] = field(default_factory=list)
    max_alt_m: float | None = None
    positions: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, NED
    targets: list[tuple[float, float, float, float]] = field(default_factory=list)  # t, NED
    values: dict[str, list[tuple[float, float]]] = field(default_factory=dict)  # name: (t, v)
    indices: list[tuple[float, float, float, float]] = field(default_factory=list)
    """DEBUG_VECT SUP samples: (vehicle time [s], P, Psi, flight time [s])."""
    params: dict[str, tuple[float, int]] = field(default_factory=dict)  # (field, param_type)
    messages: int = 0
    armed: bool | None = None  # the autopilot's HEARTBEAT armed flag (None: none seen yet)
    sessions: list[float | None] = field(default_factory=list)
    """Per arming seen in the log: the last E_J [J] after it (None: none came)."""

    def add(self, m: Any) -> str | None:
        """Take one message; returns the event text if it is a switch event."""
        kind = m.get_type()
        if kind == "BAD_DATA":
            return None
        self.messages += 1
        if kind == "STATUSTEXT":
            text = _name(m.text)
            if is_switch_event(text):
                self.events.append(text)
                return text
        elif kind == "MISSION_ITEM_REACHED":
            if m.seq not in self.reached:
                self.reached.append(int(m.seq))
        elif kind == "GLOBAL_POSITION_INT":
            alt = m.relative_alt / 1000.0
            self.max_alt_m = alt if self.max_alt_m is None else max(self.max_alt_m, alt)
        elif kind == "LOCAL_POSITION_NED":
            self.positions.append((m.time_boot_ms / 1000.0, m.x, m.y, m.z))
        elif kind == "POSITION_TARGET_LOCAL_NED":
            self.targets.append((m.time_boot_ms / 1000.0, m.x, m.y, m.z))
        elif kind == "HEARTBEAT":
            self._heartbeat(m)
        elif kind == "NAMED_VALUE_FLOAT":
            name = _name(m.name)
            self.values.setdefault(name, []).append((m.time_boot_ms / 1000.0, m.value))
            if name == "E_J" and self.sessions:
                self.sessions[-1] = float(m.value)
        elif kind == "DEBUG_VECT" and _name(m.name) == SUPERVISOR_VECT:
            self.indices.append((m.time_usec * 1e-6, m.x, m.y, m.z))
        elif kind == "PARAM_VALUE":
            self.params[_name(m.param_id)] = (float(m.param_value), int(m.param_type))
        return None

    def _heartbeat(self, m: Any) -> None:
        """An arming (disarmed -> armed) opens an energy session; ground stations'
        heartbeats (MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID) are not the vehicle's."""
        if m.type == 6 or m.autopilot == 8:
            return
        armed = bool(m.base_mode & 128)  # MAV_MODE_FLAG_SAFETY_ARMED
        if armed and self.armed is False:
            self.sessions.append(None)
        self.armed = armed

    @property
    def switches(self) -> int:
        """Law changes (switch and switch_back events)."""
        return sum(e.startswith("switch") for e in self.events)

    def track(self) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        """(t [s], position (N, 3), reference (N, 3)) paired in vehicle time, or None."""
        if len(self.targets) < 2 or not self.positions:
            return None
        ref = np.array(sorted(self.targets))
        pos = np.array(sorted(self.positions))
        inside = (pos[:, 0] >= ref[0, 0]) & (pos[:, 0] <= ref[-1, 0])
        pos = pos[inside]
        if len(pos) == 0:
            return None
        x_ref = np.stack([np.interp(pos[:, 0], ref[:, 0], ref[:, i]) for i in (1, 2, 3)], axis=1)
        return pos[:, 0], pos[:, 1:4], x_ref

    def rmse_m(self) -> float | None:
        """RMSE [m] of the reported position against the reference flown (None: not in log)."""
        tr = self.track()
        return None if tr is None else rmse(tr[1], tr[2])

    def energy_kj(self) -> float | None:
        """Rotor energy since the log's first arming [kJ] (None: no arming, or no ``E_J``
        after one, in the log)."""
        seen = [e for e in self.sessions if e is not None]
        return sum(seen) / 1e3 if seen else None

    def duration_s(self) -> float | None:
        """Vehicle seconds the reference was flown (POSITION_TARGET_LOCAL_NED span)."""
        if len(self.targets) < 2:
            return None
        times = [t for t, *_ in self.targets]
        return max(times) - min(times)

    def summary(self) -> dict[str, object]:
        """The numbers of the flight; None where the log lacks what they need."""

        def num(v: float | None, digits: int) -> float | None:
            return None if v is None or not math.isfinite(v) else round(v, digits)

        return {
            "duration_s": num(self.duration_s(), 2),
            "items_reached": len(self.reached),
            "switches": self.switches,
            "events": list(self.events),
            "max_alt_m": num(self.max_alt_m, 2),
            "rmse_m": num(self.rmse_m(), 4),
            "energy_kj": num(self.energy_kj(), 4),
            "messages": self.messages,
        }


def shown(value: object, unit: str = "", fmt: str = "{:.3f}") -> str:
    """A summary value as text: the number with its unit, or "not in log"."""
    if value is None:
        return NOT_IN_LOG
    return fmt.format(value) + (f" {unit}" if unit else "")
