"""Our own telemetry on the ground-station links: names, codes and event texts.

No standard MAVLink message names a control law, so the switching is told
with generic messages, all sent by the autopilot (component 1):

- NAMED_VALUE_FLOAT (251), 10 Hz by default, ``time_boot_ms`` = sim time:

  ============  =====================================================
  ``P``         proactive trajectory index [-] (Eq. 38)
  ``Psi``       attitude risk index [-] (Eq. 39)
  ``law``       law in charge: :data:`LAW_CODES` (0 euler, 1 geometric)
  ``tier``      Psi tier: :class:`Tier` (0 low, 1 medium, 2 high)
  ``E_J``       rotor energy since arming [J] (:mod:`mavcontract.energy`)
  ============  =====================================================

- DEBUG_VECT (250) named :data:`SUPERVISOR_VECT` (``SUP``), off unless asked
  for with SET_MESSAGE_INTERVAL: x = P, y = Psi, z = flight time [s] (the
  supervisor's clock), ``time_usec`` = sim time; one per supervised step.
- POSITION_TARGET_LOCAL_NED (85): the reference flown this step (x, v, a
  NED; yaw, yaw rate; type_mask 0: every field valid).
- STATUSTEXT (253): one per supervisor event, :func:`event_text`
  (``switch t=12.45s P=0.71 Psi=0.62 geometric``), which :func:`parse_event`
  reads back; any other text is the vehicle speaking (modes, failsafes).

The parameter ``SW_VARIANT`` carries a :class:`Variant` by its index in
:data:`VARIANTS`.
"""

from __future__ import annotations

import enum
import re
from typing import NamedTuple

__all__ = [
    "EVENT_KINDS",
    "LAW_CODES",
    "NAMED_VALUES",
    "SUPERVISOR_VECT",
    "VARIANTS",
    "EventText",
    "Law",
    "Tier",
    "Variant",
    "event_text",
    "law_fault_text",
    "law_name",
    "tier_name",
    "parse_event",
]


class Law(enum.Enum):
    """The control law in charge."""

    EULER = "euler"
    GEOMETRIC = "geometric"


class Variant(enum.Enum):
    """Switching rule; the fixed laws are variants with no transitions."""

    DUAL = "switched"
    PROACTIVE = "proactive"
    ATTITUDE = "attitude"
    EULER = "euler"
    GEOMETRIC = "geometric"


class Tier(enum.IntEnum):
    """Attitude risk tiers of Table 4."""

    LOW = 0
    MEDIUM = 1
    HIGH = 2


#: SW_VARIANT value -> rule (the index is the wire value)
VARIANTS: list[Variant] = list(Variant)
#: NAMED_VALUE_FLOAT ``law`` value of each law
LAW_CODES: dict[Law, float] = {Law.EULER: 0.0, Law.GEOMETRIC: 1.0}
#: NAMED_VALUE_FLOAT names, in the order sent
NAMED_VALUES = ("P", "Psi", "law", "tier", "E_J")
#: DEBUG_VECT name of the per-step supervisor indices (P, Psi, flight time)
SUPERVISOR_VECT = "SUP"
EVENT_KINDS = ("warning", "switch", "switch_back")
_EVENT_RE = re.compile(
    r"^(warning|switch|switch_back) t=(-?[\d.]+)s P=(\S+) Psi=(\S+) (euler|geometric)"
)


def law_name(code: float) -> str:
    """The law a NAMED_VALUE_FLOAT ``law`` value names (``?`` if none)."""
    for law, value in LAW_CODES.items():
        if value == code:
            return law.value
    return "?"


def tier_name(code: float) -> str:
    """The tier a NAMED_VALUE_FLOAT ``tier`` value names (``?`` if none)."""
    return Tier(int(code)).name.lower() if code in (0.0, 1.0, 2.0) else "?"


def event_text(kind: str, t: float, p: float, psi: float, law: Law) -> str:
    """The STATUSTEXT of a supervisor event (50 characters at most)."""
    return f"{kind} t={t:.2f}s P={p:.3g} Psi={psi:.2f} {law.value}"[:50]


def law_fault_text(t: float, reason: str) -> str:
    """The STATUSTEXT (severity CRITICAL) of a user's law failing at flight time ``t`` [s]:
    the built-in Euler law flies on. Over 50 characters it goes as MAVLink 2 chunks."""
    return f"law fault t={t:.2f}s, Euler law flies: {reason}"


class EventText(NamedTuple):
    """A supervisor event read back from its STATUSTEXT."""

    kind: str
    t: float
    p: float
    psi: float
    law: Law


def parse_event(text: str) -> EventText | None:
    """The event a STATUSTEXT tells, or None if it is not one of ours."""
    m = _EVENT_RE.match(text)
    if m is None:
        return None
    try:
        return EventText(m[1], float(m[2]), float(m[3]), float(m[4]), Law(m[5]))
    except ValueError:
        return None
