"""Bring your own law: load a control law named ``package.module:Class`` or by entry point.

The contract is the one the built-in laws keep (:class:`autopilot.controller.ControlLaw`)::

    law = Class(preset)                      # the Preset: vehicle, gains, Ts
    law.reset()                              # a new flight, or it takes over
    cmd = law.update(t, state, ref)          # -> Command(thrust_n, moment_nm (3,), law)

``t`` [s] is flight time, ``state`` a :class:`State` (world NED, body FRD,
scalar-last quaternion), ``ref`` a :class:`Reference`; the command is the
collective thrust [N] along -b3 and the body moment [N m], FRD. A class may
have a ``name`` (default its qualified name).

A spec is a variant name (``euler``, ``geometric``, ``switched``, ``proactive``,
``attitude``), ``package.module:Class`` (the module is looked up on ``sys.path``
with the current directory first, as ``uvicorn app:app`` does), or the name of
an entry point of the group :data:`ENTRY_POINT_GROUP` an installed package
declares::

    [project.entry-points."dualswitch.laws"]
    my_pd = "my_package.laws:MyPD"

:class:`LawChoice` is what a command line chose: the switching rule, and
which classes fly its Euler and geometric sides.
"""

from __future__ import annotations

import importlib
import math
import os
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from autopilot.control.types import Command
from autopilot.supervisor import Law, Variant
from mavcontract.lawspec import ENTRY_POINT_GROUP, VARIANTS, installed_laws, law_label

__all__ = [
    "ENTRY_POINT_GROUP",
    "LawChoice",
    "LawSpecError",
    "check_command",
    "entry_point_laws",
    "load_law_class",
]


class LawSpecError(ValueError):
    """A law spec that names nothing loadable, or a class that breaks the contract."""


def entry_point_laws() -> dict[str, str]:
    """Installed laws: entry point name -> ``module:Class`` (nothing is imported)."""
    return installed_laws()


def _import_module(name: str) -> Any:
    here = os.getcwd()
    if here not in sys.path and "" not in sys.path:
        sys.path.insert(0, here)
    try:
        return importlib.import_module(name)
    except ImportError as exc:
        raise LawSpecError(f"cannot import {name!r}: {exc}") from None
    except Exception as exc:  # noqa: BLE001 - user code failing at import
        raise LawSpecError(f"importing {name!r} failed: {type(exc).__name__}: {exc}") from None


def load_law_class(spec: str) -> type:
    """The class ``spec`` names (``module:Class`` or an entry point name).

    Raises
    ------
    LawSpecError
        If the module or attribute is missing, or the object has no ``update``
        and ``reset``.
    """
    target = spec
    if ":" not in spec:
        installed = entry_point_laws()
        if spec not in installed:
            known = ", ".join(sorted(installed)) or "none installed"
            raise LawSpecError(
                f"{spec!r} is not a law: give one of {', '.join(VARIANTS)}, "
                f"package.module:Class, or an entry point of {ENTRY_POINT_GROUP} ({known})"
            )
        target = installed[spec]
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise LawSpecError(f"{spec!r}: give package.module:Class")
    obj: Any = _import_module(module_name)
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise LawSpecError(f"{module_name!r} has no {attr!r}")
        obj = getattr(obj, part)
    if not isinstance(obj, type):
        raise LawSpecError(f"{target!r} is not a class")
    for method in ("update", "reset"):
        if not callable(getattr(obj, method, None)):
            raise LawSpecError(f"{target!r} has no {method}() (see README: Bring your own law)")
    return obj


def check_command(cmd: object) -> Command:
    """``cmd`` as a :class:`Command` if it keeps the contract; else ``ValueError`` saying why.

    Thrust a finite float >= 0 [N]; moment 3 finite numbers [N m].
    """
    if not isinstance(cmd, tuple) or len(cmd) != 3:
        raise ValueError(f"returned {type(cmd).__name__}, not a Command(thrust_n, moment_nm, law)")
    thrust, moment, law = cmd
    try:
        thrust = float(thrust)
        moment = np.asarray(moment, dtype=float)
    except (TypeError, ValueError):
        raise ValueError("thrust or moment is not numeric") from None
    if moment.shape != (3,):
        raise ValueError(f"moment has shape {moment.shape}, not (3,)")
    if not (math.isfinite(thrust) and np.isfinite(moment).all()):
        raise ValueError("thrust or moment is not finite")
    if thrust < 0.0:
        raise ValueError(f"thrust {thrust:g} N is negative")
    return Command(thrust, moment, str(law))


@dataclass(frozen=True)
class LawChoice:
    """The rule and the classes of its two sides, as a command line chose them.

    ``euler`` / ``geometric``: a spec replacing the built-in law of that side
    (``None``: the built-in). A law flown alone (``--law module:Class``) is the
    fixed Euler variant with its Euler side replaced.
    """

    variant: Variant = Variant.DUAL
    euler: str | None = None
    geometric: str | None = None

    @staticmethod
    def parse(
        law: str, euler_law: str | None = None, geometric_law: str | None = None
    ) -> LawChoice:
        """From ``--law``, ``--euler-law`` and ``--geometric-law``; ``LawSpecError`` if
        the combination makes no sense (nothing is imported here)."""
        if law.lower() in VARIANTS:
            return LawChoice(Variant(law.lower()), euler_law, geometric_law)
        if euler_law or geometric_law:
            raise LawSpecError(
                f"--law {law} flies that law alone; to switch between your laws give "
                "--law switched with --euler-law and/or --geometric-law"
            )
        return LawChoice(Variant.EULER, law, None)

    @property
    def custom(self) -> dict[Law, str]:
        """The sides that are replaced: law slot -> spec."""
        out = {}
        if self.euler:
            out[Law.EULER] = self.euler
        if self.geometric:
            out[Law.GEOMETRIC] = self.geometric
        return out

    @property
    def label(self) -> str:
        """How results name it: the variant, the spec of a law flown alone, or
        ``switched[euler=a:A,geometric=b:B]``."""
        if self.variant is Variant.EULER and self.euler and not self.geometric:
            return self.euler
        return law_label(self.variant.value, self.euler, self.geometric)

    def load(self) -> dict[Law, type]:
        """Import every replaced side (``LawSpecError`` if one cannot be)."""
        return {law: load_law_class(spec) for law, spec in self.custom.items()}
