"""The parameters a ground station can read and set, over the presets.

Every exposed parameter is a field of a preset dataclass (gains, thresholds,
supervisor settings) or one of the few autopilot-level settings below; names
are PX4-like and at most 16 characters. Values, units and ranges come from
the field's metadata, so nothing here repeats a number. Integers and booleans
travel as INT32, bytewise in the float field (PX4's convention); the rest as
REAL32. Setting one validates it against its range (out of range or of the
wrong type: refused, the old value kept) and rebuilds the preset; the
autopilot applies it at its next control step. The values are saved to a
JSON file in the state directory, written atomically (write, then rename); a
corrupt file is reported and ignored.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import struct
from dataclasses import dataclass
from pathlib import Path

from autopilot.supervisor import Variant
from mavcontract.presets import PRESETS, Preset, spec_of

__all__ = [
    "MISSION_SPEED_M_S",
    "TAKEOFF_ALT_M",
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
    "ParamDef",
    "ParameterStore",
]

MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
VARIANTS = list(Variant)
PRESET_NAMES = list(PRESETS)


@dataclass(frozen=True)
class ParamDef:
    """One exposed parameter: where its value lives and how it travels."""

    name: str
    group: str | None  # attribute of Preset (``supervisor``...) or None for our own
    field: str  # field of that group, or our own key
    integer: bool


def _defs() -> list[ParamDef]:
    table = [
        ("SW_P_TH", "supervisor", "p_th"),
        ("SW_HYST", "supervisor", "hysteresis"),
        ("SW_PSI_MED", "supervisor", "psi_medium"),
        ("SW_PSI_HIGH", "supervisor", "psi_high"),
        ("SW_LAMBDA", "supervisor", "decay_lambda"),
        ("SW_NW", "supervisor", "window_n"),
        ("SW_JLIM", "supervisor", "jerk_limit_m_s3"),
        ("SW_W_KAPPA", "supervisor", "weight_curvature"),
        ("SW_W_JERK", "supervisor", "weight_jerk"),
        ("SW_REARM", "supervisor", "warning_rearm_s"),
        ("EUL_KP_XY", "euler", "kp_xy"),
        ("EUL_KP_Z", "euler", "kp_z"),
        ("EUL_KD_XY", "euler", "kd_xy"),
        ("EUL_KD_Z", "euler", "kd_z"),
        ("EUL_KP_ATT", "euler", "kp_att"),
        ("EUL_KD_ATT", "euler", "kd_att"),
        ("EUL_KP_YAW", "euler", "kp_yaw"),
        ("EUL_KD_YAW", "euler", "kd_yaw"),
        ("EUL_TILT_MAX", "euler", "max_tilt_rad"),
        ("EUL_TILT_CMP", "euler", "tilt_compensation"),
        ("GEO_KX", "geometric", "kx"),
        ("GEO_KV", "geometric", "kv"),
        ("GEO_KR", "geometric", "kr"),
        ("GEO_KW", "geometric", "kw"),
        ("GEO_PER_MASS", "geometric", "per_unit_mass"),
        ("FS_EKF_RATIO", "estimator", "unhealthy_ratio"),
    ]
    out = [
        ParamDef("SYS_PRESET", None, "preset", True),
        ParamDef("SW_VARIANT", None, "variant", True),
    ]
    for name, group, fname in table:
        kind = type(getattr(getattr(PRESETS["paper"], group), fname))
        out.append(ParamDef(name, group, fname, kind in (int, bool)))
    out.append(ParamDef("MIS_TAKEOFF_ALT", None, "takeoff_alt_m", False))
    out.append(ParamDef("SYS_AUTOSTART", None, "autostart", True))
    out += [ParamDef(name, None, name, isinstance(OWN[name][0], int)) for name in SAFETY]
    assert all(len(d.name) <= 16 for d in out)
    return out


TAKEOFF_ALT_M = 2.5  # PX4's MIS_TAKEOFF_ALT default
MISSION_SPEED_M_S = 5.0  # a mission's speed until its first DO_CHANGE_SPEED

#: our own settings: (default, min, max, unit, meaning)
OWN = {
    "preset": (0, 0, len(PRESET_NAMES) - 1, "-", "0 paper, 1 tuned: reloads every gain"),
    "variant": (VARIANTS.index(Variant.DUAL), 0, len(VARIANTS) - 1, "-",
                "rule: " + ", ".join(f"{i} {v.value}" for i, v in enumerate(VARIANTS))),
    "takeoff_alt_m": (TAKEOFF_ALT_M, 0.5, 100.0, "m", "takeoff altitude above home"),
    "autostart": (0, 0, 0, "-", "PX4 airframe id QGC reads; fixed 0 (SITL quadrotor)"),
}  # fmt: skip

#: failsafe action codes (every *_ACT / GF_ACTION parameter): what the vehicle does
ACTIONS = {0: "warn", 1: "hold", 2: "return", 3: "land"}
_ACT = ", ".join(f"{k} {v}" for k, v in ACTIONS.items())

#: the safety settings (pre-arm, failsafes, mission limits): PX4 names and defaults
#: where PX4 has them; (default, min, max, unit, meaning). Timeouts are sim seconds.
SAFETY = {
    "COM_DISARM_PRFLT": (10.0, 0.0, 300.0, "s", "no takeoff this long after arming: disarm; 0 off"),
    "COM_DL_LOSS_T": (10.0, 1.0, 300.0, "s", "GCS heartbeat silence that is a link loss"),
    "NAV_DLL_ACT": (2, 0, 3, "-", f"GCS link loss action (PX4: 0 off): {_ACT}"),
    "FS_SENS_LOSS_T": (1.0, 0.1, 60.0, "s", "no HIL_SENSOR this long: sensor link loss"),
    "FS_SENS_ACT": (3, 0, 3, "-", f"sensor link loss action: {_ACT}"),
    "FS_EKF_T": (1.0, 0.1, 60.0, "s", "innovation ratio over FS_EKF_RATIO this long: failure"),
    "FS_EKF_ACT": (3, 0, 3, "-", f"estimator failure action: {_ACT}"),
    "GF_MAX_HOR_DIST": (1000.0, 0.0, 1e5, "m", "geofence: horizontal distance from home; 0 off"),
    "GF_MAX_VER_DIST": (120.0, 0.0, 1e4, "m", "geofence: altitude above home; 0 off"),
    "GF_ACTION": (1, 0, 3, "-", f"geofence breach action: {_ACT}"),
    "BAT_LOW_THR": (0.15, 0.0, 0.5, "-", "battery fraction: warning (and no arming)"),
    "BAT_CRIT_THR": (0.07, 0.0, 0.5, "-", "battery fraction: COM_LOW_BAT_ACT"),
    "BAT_EMERGEN_THR": (0.05, 0.0, 0.5, "-", "battery fraction: land now"),
    "COM_LOW_BAT_ACT": (2, 0, 3, "-", f"action at BAT_CRIT_THR: {_ACT}"),
    "MIS_DIST_1WP": (900.0, 0.0, 1e5, "m", "mission: max distance home to first item; 0 off"),
    "MIS_DIST_WPS": (900.0, 0.0, 1e5, "m", "mission: max distance between items; 0 off"),
}  # fmt: skip
OWN.update(SAFETY)


class ParameterStore:
    """Current values of every exposed parameter, and the preset they make.

    Parameters
    ----------
    preset : Preset
    variant : Variant
    path : Path, optional
        JSON file to persist to (and load from at start).
    """

    def __init__(self, preset: Preset, variant: Variant, path: Path | None = None) -> None:
        self.defs = _defs()
        self._by_name = {d.name: i for i, d in enumerate(self.defs)}
        self.path = path
        self.version = 0  # bumps on every change: the autopilot re-applies then
        self.warnings: list[str] = []
        self._own: dict[str, float] = {k: v[0] for k, v in OWN.items()}
        self._own["preset"] = PRESET_NAMES.index(preset.name)
        self._own["variant"] = VARIANTS.index(variant)
        self.preset = preset
        if path is not None and path.exists():
            self._load(path)

    # -- access -----------------------------------------------------------
    @property
    def count(self) -> int:
        return len(self.defs)

    @property
    def variant(self) -> Variant:
        return VARIANTS[int(self._own["variant"])]

    def index(self, name: str) -> int:
        """Index of ``name``; KeyError if unknown."""
        return self._by_name[name]

    def get(self, name: str) -> float:
        d = self.defs[self.index(name)]
        if d.group is None:
            return self._own[d.field]
        value = getattr(getattr(self.preset, d.group), d.field)
        return float(value)

    def limits(self, name: str) -> tuple[float, float]:
        d = self.defs[self.index(name)]
        if d.group is None:
            return float(OWN[d.field][1]), float(OWN[d.field][2])
        meta = spec_of(getattr(self.preset, d.group), d.field)
        return float(meta["min"]), float(meta["max"])

    def set(self, name: str, value: float) -> str | None:
        """Set ``name``; returns None if accepted, else the reason it was refused."""
        if name not in self._by_name:
            return f"unknown parameter {name!r}"
        d = self.defs[self.index(name)]
        lo, hi = self.limits(name)
        if not math.isfinite(value):
            return f"{name}: {value} is not a finite number"
        if d.integer and value != int(value):
            return f"{name}: {value} is not a whole number"
        if not lo <= value <= hi:
            return f"{name}: {value:g} is outside [{lo:g}, {hi:g}]"
        if d.group is None:
            self._own[d.field] = int(value) if d.integer else float(value)
            if d.field == "preset":
                self.preset = PRESETS[PRESET_NAMES[int(value)]]
        else:
            group = getattr(self.preset, d.group)
            current = getattr(group, d.field)
            typed: float | int | bool = type(current)(int(value) if d.integer else value)
            new_group = dataclasses.replace(group, **{d.field: typed})
            self.preset = dataclasses.replace(self.preset, **{d.group: new_group})
        self.version += 1
        self.save()
        return None

    # -- the wire ---------------------------------------------------------
    def encode(self, name: str) -> tuple[float, int]:
        """(float field, MAV_PARAM_TYPE) of ``name``: integers bytewise in the float."""
        d = self.defs[self.index(name)]
        if d.integer:
            raw = struct.unpack("<f", struct.pack("<i", int(self.get(name))))[0]
            return raw, MAV_PARAM_TYPE_INT32
        return self.get(name), MAV_PARAM_TYPE_REAL32

    def decode(self, name: str, value: float, param_type: int) -> float:
        """The value a PARAM_SET carries (bytewise integers unpacked)."""
        if param_type == MAV_PARAM_TYPE_REAL32:
            return float(value)
        if param_type in (1, 2, 3, 4, 5, 6):  # (U)INT8..INT32, bytewise
            return float(struct.unpack("<i", struct.pack("<f", value))[0])
        return math.nan

    # -- persistence ------------------------------------------------------
    def values(self) -> dict[str, float]:
        return {d.name: self.get(d.name) for d in self.defs}

    def save(self) -> None:
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text(json.dumps(self.values(), indent=1, sort_keys=True))
        os.replace(tmp, self.path)

    def _load(self, path: Path) -> None:
        try:
            data = json.loads(path.read_text())
            if not isinstance(data, dict):
                raise ValueError("not a JSON object")
        except (OSError, ValueError) as exc:
            self.warnings.append(f"parameter file {path.name} ignored: {exc}")
            return
        # the preset first: it resets every gain the file may then override
        order = sorted(data, key=lambda n: n != "SYS_PRESET")
        saved_path, self.path = self.path, None  # no rewrite while loading
        for name in order:
            value = data[name]
            if not isinstance(value, (int, float)):
                self.warnings.append(f"parameter {name} in {path.name} ignored: not a number")
                continue
            reason = self.set(name, float(value))
            if reason:
                self.warnings.append(f"parameter in {path.name} ignored: {reason}")
        self.path = saved_path
