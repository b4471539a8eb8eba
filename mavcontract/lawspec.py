"""How a control law is named on the command lines (``--law``, ``--euler-law``,
``--geometric-law``): the contract between ``gcs`` (which passes the name on),
``sim`` and ``autopilot serve`` (which import it; ``autopilot.control.custom``).

A name is a variant (:class:`mavcontract.streams.Variant`), ``package.module:Class``,
or the name of an entry point of the group :data:`ENTRY_POINT_GROUP` that an
installed package declares. Checking the form here imports nothing of the law.
"""

from __future__ import annotations

import re
from importlib import metadata

from mavcontract.streams import Variant

__all__ = [
    "ENTRY_POINT_GROUP",
    "SPEC",
    "VARIANTS",
    "form_error",
    "installed_laws",
    "law_label",
]

ENTRY_POINT_GROUP = "dualswitch.laws"
#: ``package.module:Class`` (the attribute may be dotted: ``module:Outer.Inner``)
SPEC = re.compile(r"[A-Za-z_][\w.]*:[A-Za-z_][\w.]*")
#: the variant names ``--law`` takes
VARIANTS = tuple(v.value for v in Variant)


def installed_laws() -> dict[str, str]:
    """Installed laws: entry point name -> ``module:Class`` (nothing is imported)."""
    return {ep.name: ep.value for ep in metadata.entry_points(group=ENTRY_POINT_GROUP)}


def form_error(value: str, variant_allowed: bool = True) -> str | None:
    """Why ``value`` is not a law name by its form (None: it is one)."""
    if variant_allowed and value.lower() in VARIANTS:
        return None
    if SPEC.fullmatch(value) or value in installed_laws():
        return None
    what = ", ".join(VARIANTS) + ", " if variant_allowed else ""
    return (
        f"{value!r} is not a law: give {what}package.module:Class, or an entry point of "
        f"{ENTRY_POINT_GROUP} ({', '.join(sorted(installed_laws())) or 'none installed'})"
    )


def law_label(law: str, euler_law: str | None = None, geometric_law: str | None = None) -> str:
    """How results and ground tools name a choice of laws: ``law`` (a variant or a
    law flown alone), or ``rule[euler=a:A,geometric=b:B]`` with the sides replaced."""
    sides = [f"{n}={spec}" for n, spec in (("euler", euler_law), ("geometric", geometric_law))
             if spec]  # fmt: skip
    return f"{law}[{','.join(sides)}]" if sides else law
