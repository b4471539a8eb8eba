"""``gcs watch``: live telemetry and switch events from any MAVLink vehicle.

What it follows (all optional: a vehicle without our switch telemetry shows
dashes): HEARTBEAT (mode, armed), GLOBAL_POSITION_INT (latitude, longitude
[deg], altitude above home [m]), NAMED_VALUE_FLOAT ``P``, ``Psi``, ``law``
(0 Euler, 1 geometric), ``tier`` (0 low, 1 medium, 2 high), and every
STATUSTEXT, printed as it arrives. A mode or arming change is printed as an
event too. Two views: a ``rich`` live table with the events scrolling above
it, or plain lines (a status line a second), for logs and pipes.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from gcs.commands import armed, mode_name
from gcs.link import LinkError, target
from gcs.statustext import StatusTexts
from mavcontract.streams import law_name, tier_name

__all__ = ["Telemetry", "watch"]

KINDS = ["HEARTBEAT", "GLOBAL_POSITION_INT", "NAMED_VALUE_FLOAT", "STATUSTEXT"]


@dataclass
class Telemetry:
    """The latest of each value (None: not heard yet)."""

    mode: str | None = None
    armed: bool | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    alt_m: float | None = None  # above home
    values: dict[str, float] = field(default_factory=dict)  # NAMED_VALUE_FLOAT by name
    texts: StatusTexts = field(default_factory=StatusTexts)  # long texts' chunks rejoined

    def rows(self) -> list[tuple[str, str]]:
        """(label, text) of every field, for either view."""

        def num(v: float | None, fmt: str) -> str:
            return "-" if v is None else format(v, fmt)

        law = self.values.get("law")
        tier = self.values.get("tier")
        return [
            ("mode", self.mode or "-"),
            ("armed", "-" if self.armed is None else ("yes" if self.armed else "no")),
            ("position", "-" if self.lat_deg is None
             else f"{self.lat_deg:.7f} {self.lon_deg:.7f}"),
            ("altitude", num(self.alt_m, ".2f") + (" m" if self.alt_m is not None else "")),
            ("law", "-" if law is None else law_name(law)),
            ("P", num(self.values.get("P"), ".3f")),
            ("Psi", num(self.values.get("Psi"), ".3f")),
            ("tier", "-" if tier is None else tier_name(tier)),
        ]  # fmt: skip

    def line(self) -> str:
        return "  ".join(f"{label} {text}" for label, text in self.rows())


def _update(t: Telemetry, m: Any, vehicle: tuple[int, int]) -> list[str]:
    """Fold message ``m`` from ``vehicle`` (system, component) into ``t``; the event
    lines it makes."""
    kind = m.get_type()
    if m.get_srcSystem() != vehicle[0]:
        return []
    if kind == "STATUSTEXT":
        text = t.texts.add(m)
        return [] if text is None else [f"vehicle: {text}"]
    if kind == "HEARTBEAT":
        if m.get_srcComponent() != vehicle[1]:
            return []
        events = []
        mode, is_armed = mode_name(m), armed(m)
        if mode != t.mode:
            events.append(f"mode {mode}")
        if is_armed != t.armed:
            events.append("armed" if is_armed else "disarmed")
        t.mode, t.armed = mode, is_armed
        return events
    if kind == "GLOBAL_POSITION_INT":
        t.lat_deg, t.lon_deg, t.alt_m = m.lat * 1e-7, m.lon * 1e-7, m.relative_alt / 1000.0
    elif kind == "NAMED_VALUE_FLOAT":
        name = m.name.decode() if isinstance(m.name, bytes) else str(m.name)
        t.values[name.split("\x00", 1)[0]] = float(m.value)
    return []


def watch(
    conn: Any, duration_s: float | None, timeout_s: float, plain: bool,
    echo: Callable[[str], None],
) -> Telemetry:  # fmt: skip
    """Follow the vehicle on ``conn`` for ``duration_s`` (None: until Ctrl-C, which
    the caller catches); :class:`LinkError` if it is silent for ``timeout_s``."""
    t = Telemetry()
    end = time.monotonic() + duration_s if duration_s is not None else float("inf")
    if plain:
        _loop(conn, t, end, timeout_s, echo, lambda: echo(t.line()), period_s=1.0)
        return t
    from rich.console import Console
    from rich.live import Live
    from rich.table import Table

    console = Console()

    def table() -> Table:
        tab = Table(title=f"vehicle {conn.target_system}", show_header=False)
        for label, text in t.rows():
            tab.add_row(label, text)
        return tab

    with Live(table(), console=console, refresh_per_second=4, transient=False) as live:
        _loop(conn, t, end, timeout_s, console.print, lambda: live.update(table()), period_s=0.25)
    return t


def _loop(
    conn: Any, t: Telemetry, end: float, timeout_s: float, event: Callable[[str], None],
    status: Callable[[], None], period_s: float,
) -> None:  # fmt: skip
    """Until ``end`` (monotonic): ``event`` each event line, ``status`` every ``period_s``."""
    vehicle = target(conn)
    last_heard = time.monotonic()
    next_status = time.monotonic() + period_s  # a first status after one period
    while time.monotonic() < end:
        wait = min(0.2, max(0.01, end - time.monotonic()))
        m = conn.recv_match(type=KINDS, blocking=True, timeout=wait)
        now = time.monotonic()
        if m is not None:
            last_heard = now
            for line in _update(t, m, vehicle):
                event(line)
        elif now - last_heard > timeout_s:
            raise LinkError(f"the vehicle went silent for {timeout_s:g} s")
        if now >= next_status:
            next_status = now + period_s
            status()
