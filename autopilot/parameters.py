"""The parameters a ground station reads and sets: current values over one preset.

What the parameters are (MAVLink name, type, unit, range, default, source,
description) is declared once, on the preset fields
(:data:`mavcontract.presets.PARAMETERS`); this store holds the current
:class:`~mavcontract.presets.Preset` they make, so the flight code reads them
typed (``store.preset.safety.dl_loss_s``) and the ground-station link by name.

Setting one validates it against its declared range and type (out of range,
not a whole number for an integer, or sent as the wrong MAV_PARAM_TYPE:
refused with the reason, the old value kept) and rebuilds the preset; the
autopilot applies it at its next control step. The values are saved to
``params.json`` in the state directory through :mod:`autopilot.statefile`
(written atomically); a file that cannot be used is set aside as
``params.json.corrupt`` with one line said, and the defaults fly.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from autopilot.statefile import read_json, reject, write_json
from mavcontract.presets import (
    PARAMETERS,
    PARAMETERS_BY_NAME,
    PRESET_NAMES,
    PRESETS,
    ParamSpec,
    Preset,
)
from mavcontract.streams import VARIANTS, Variant

__all__ = ["ParameterStore"]


class ParameterStore:
    """Current values of every ground-station parameter, and the preset they make.

    Parameters
    ----------
    preset : Preset
        The gains and settings to start from (``autopilot serve --preset``).
    variant : Variant
        The switching rule to start with (``--law``): SW_VARIANT.
    path : Path, optional
        JSON file to persist to (and load from at start).
    """

    def __init__(self, preset: Preset, variant: Variant, path: Path | None = None) -> None:
        self.defs: tuple[ParamSpec, ...] = PARAMETERS
        self._index = {d.name: i for i, d in enumerate(self.defs)}
        self.path = path
        self.version = 0  # bumps on every change: the autopilot re-applies then
        self.warnings: list[str] = []
        system = dataclasses.replace(preset.system, variant=VARIANTS.index(variant))
        self.preset = dataclasses.replace(preset, system=system)
        if path is not None:
            self._load_file(path)

    # -- access -----------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.defs)

    @property
    def names(self) -> tuple[str, ...]:
        """Every parameter name, in index order."""
        return tuple(d.name for d in self.defs)

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    @property
    def variant(self) -> Variant:
        return self.preset.system.rule

    def index(self, name: str) -> int:
        """Index of ``name``; KeyError if unknown."""
        return self._index[name]

    def spec(self, name: str) -> ParamSpec:
        """The declaration of ``name``; KeyError if unknown."""
        return PARAMETERS_BY_NAME[name]

    def get(self, name: str) -> float:
        """The current value of ``name`` (whole numbers as floats); KeyError if unknown."""
        d = self.spec(name)
        return float(getattr(getattr(self.preset, d.group), d.field))

    def limits(self, name: str) -> tuple[float, float]:
        d = self.spec(name)
        return d.lo, d.hi

    def values(self) -> dict[str, float]:
        return {d.name: self.get(d.name) for d in self.defs}

    # -- changes ------------------------------------------------------------
    def set(self, name: str, value: float) -> str | None:
        """Set ``name``; returns None if accepted, else the reason it was refused."""
        reason = self._apply(name, value)
        if reason is None:
            self.version += 1
            self.save()
        return reason

    def set_wire(self, name: str, raw: float, param_type: int) -> str | None:
        """A PARAM_SET: its float field and MAV_PARAM_TYPE; None if taken, else why not
        (a type that is not the parameter's is refused, as PX4 does)."""
        if name not in self._index:
            return f"unknown parameter {name!r}"
        try:
            value = self.decode(name, raw, param_type)
        except ValueError as exc:
            return str(exc)
        return self.set(name, value)

    def _apply(self, name: str, value: float) -> str | None:
        if name not in self._index:
            return f"unknown parameter {name!r}"
        d = self.spec(name)
        if not math.isfinite(value):
            return f"{name}: {value} is not a finite number"
        if d.integer and value != int(value):
            return f"{name}: {value} is not a whole number"
        if not d.lo <= value <= d.hi:
            return f"{name}: {value:g} is outside [{d.lo:g}, {d.hi:g}]"
        if d.group == "system" and d.field == "preset":
            self.preset = self.preset.switched_to(PRESETS[PRESET_NAMES[int(value)]])
            return None
        group = getattr(self.preset, d.group)
        current = getattr(group, d.field)
        typed: Any = type(current)(int(value) if d.integer else value)
        new_group = dataclasses.replace(group, **{d.field: typed})
        self.preset = dataclasses.replace(self.preset, **{d.group: new_group})
        return None

    # -- the wire ---------------------------------------------------------
    def encode(self, name: str) -> tuple[float, int]:
        """(float field, MAV_PARAM_TYPE) of ``name``: integers bytewise in the float."""
        d = self.spec(name)
        return d.encode(self.get(name)), d.wire_type

    def decode(self, name: str, raw: float, param_type: int) -> float:
        """The value a PARAM_SET carries (bytewise integers unpacked); ValueError if
        ``param_type`` is not the parameter's."""
        return self.spec(name).decode(raw, param_type)

    # -- persistence ------------------------------------------------------
    def save(self) -> None:
        if self.path is not None:
            write_json(self.path, self.values())

    def load(self, data: dict[Any, Any]) -> list[str]:
        """Apply the values of a decoded parameter file; why each unusable entry was
        ignored (unknown name, not a number, out of range). Never raises."""
        # the preset first: it resets every gain the file may then override
        order = sorted(data, key=lambda n: n != "SYS_PRESET")
        ignored = []
        for name in order:
            value = data[name]
            if not isinstance(name, str) or name not in self:
                ignored.append(f"{repr(name)[:24]}: unknown parameter")
                continue
            if not isinstance(value, (int, float)):  # JSON true/false are 1/0, as in Python
                ignored.append(f"{name}: not a number")
                continue
            try:
                number = float(value)
            except OverflowError:  # a whole number beyond any float
                ignored.append(f"{name}: too large")
                continue
            reason = self._apply(name, number)
            if reason is not None:
                ignored.append(reason)
        self.version += 1
        return ignored

    def _load_file(self, path: Path) -> None:
        got = read_json(path)
        if got.note is not None:
            self.warnings.append(got.note)
        if got.value is None:
            return
        if not isinstance(got.value, dict):
            self.warnings.append(reject(path, "not a JSON object"))
            return
        ignored = self.load(got.value)
        if ignored:
            # the file as read goes aside for a person to look at; what was usable stays
            aside = reject(path, "unusable values").split("; ")[-2]
            self.save()
            more = f" and {len(ignored) - 1} more" if len(ignored) > 1 else ""
            self.warnings.append(f"{path.name}: {len(ignored)} of {len(got.value)} values "
                                 f"ignored ({ignored[0]}{more}); the file as read: "
                                 f"{aside}")  # fmt: skip
