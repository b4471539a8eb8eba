"""``gcs replay``: a tlog's switch timeline, flight summary, plot, and what-if.

Reading: the tlog is read with pymavlink's log reader (``mavutil.mavlogfile``,
what ``mavutil.mavlink_connection`` returns for a log file; it is called
directly because ``mavlink_connection`` picks by name: a path containing
``/bin/`` is *executed*, ``.bin``/``.log`` go to the DataFlash reader, a colon
makes it a UDP address). MAVLink 1 and 2 frames both parse; a MAVProxy or QGC
tlog of any vehicle works, with "not in log" for what it lacks.

What-if (``--what-if P_th=0.5,...``): the thresholds act only in the
supervisor's decision half (:meth:`autopilot.supervisor.Supervisor.decide`);
its indices P and Psi do not depend on them. So the logged per-step indices
(DEBUG_VECT ``SUP``, one per control step, float32) are decided again by a
fresh :class:`~autopilot.supervisor.Supervisor` with the new thresholds. This
is exact for the thresholds (same thresholds: the same events, which the
tests check) and open loop: the vehicle's state is the one flown, not what
the other switching would have made. Parameters that change the indices
themselves (window, jerk limit, weights, lambda) are refused: replaying them
would need the per-step reference and attitude at full precision.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from gcs.flightlog import FlightRecord, event_line, shown
from mavcontract.presets import SupervisorParams, get_preset, spec_of
from mavcontract.streams import VARIANTS, Variant, event_text

if TYPE_CHECKING:
    from autopilot.parameters import ParameterStore

__all__ = [
    "NotInLogError",
    "ReplayError",
    "WhatIfError",
    "parse_what_if",
    "read_tlog",
    "replay_report",
    "supervisor_param_names",
    "what_if",
]

#: the supervisor fields a what-if may change: those that act in Supervisor.decide only
THRESHOLDS = ("p_th", "hysteresis", "psi_medium", "psi_high", "warning_rearm_s")
WARNING_T = re.compile(r"^warning t=([0-9.]+)s")
#: the least share of a file that good records must fill for it to be read as a tlog
TLOG_COVERAGE = 0.5


class ReplayError(RuntimeError):
    """The file is missing, unreadable or not a tlog (a usage error: exit 2)."""


class WhatIfError(ValueError):
    """A --what-if the user mistyped (usage error: exit 2)."""


class NotInLogError(RuntimeError):
    """The log lacks what --what-if or --plot needs (runtime error: exit 1)."""


def supervisor_param_names() -> dict[str, str]:
    """GCS parameter name (SW_P_TH...) -> SupervisorParams field, for our supervisor."""
    store = _store()
    return {d.name: d.field for d in store.defs if d.group == "supervisor"}


def _store() -> ParameterStore:
    """The autopilot's parameter table (what-if only: it re-runs autopilot code here)."""
    from autopilot.parameters import ParameterStore

    return ParameterStore(get_preset("paper"), Variant.DUAL, None)


def read_tlog(path: Path, also: Callable[[Any], None] | None = None) -> FlightRecord:
    """Every message of the tlog at ``path`` fed to a :class:`FlightRecord` (and to
    ``also``, if given: ``--web``'s feed)."""
    from pymavlink import mavutil

    if not path.is_file():
        raise ReplayError(f"cannot read {path}: no such file")
    try:
        with path.open("rb") as f:
            f.read(1)
        log = mavutil.mavlogfile(str(path), robust_parsing=True)
    except OSError as exc:
        raise ReplayError(f"cannot read {path}: {exc.strerror or exc}") from None
    record = FlightRecord()
    framed = 0  # bytes of time stamps and good frames: nearly all of a tlog
    try:
        while True:
            try:
                m = log.recv_msg()
            except Exception:  # noqa: BLE001 - a corrupt frame: skip it, read on
                continue
            if m is None:
                break
            if m.get_type() != "BAD_DATA":
                framed += 8 + len(m.get_msgbuf())
                record.add(m)
                if also is not None:
                    also(m)
    finally:
        log.close()
    # random bytes can hold a frame that passes its 16-bit CRC by chance, not a tlog's worth
    if record.messages == 0 or framed < TLOG_COVERAGE * path.stat().st_size:
        raise ReplayError(f"{path} is not a tlog (8-byte time stamp + MAVLink frame records)")
    return record


def logged_params(record: FlightRecord) -> tuple[SupervisorParams, Variant, bool]:
    """The switching rule and thresholds of the flight, and whether they came from the
    log (PARAM_VALUE SW_*, which ``gcs fly`` reads into its tlog) rather than from the
    defaults (paper preset, switched rule)."""
    preset = get_preset("paper")
    store = _store()
    names = supervisor_param_names()
    found: dict[str, Any] = {}
    for name, (raw, param_type) in record.params.items():
        if names.get(name) in THRESHOLDS:
            # PARAM_VALUE is float32: 7 significant digits give back the value that was set
            found[names[name]] = float(f"{store.decode(name, raw, param_type):.7g}")
    variant = Variant.DUAL
    if "SW_VARIANT" in record.params:
        index = store.decode("SW_VARIANT", *record.params["SW_VARIANT"])
        if index == int(index) and 0 <= index < len(VARIANTS):
            variant = VARIANTS[int(index)]
    prm = dataclasses.replace(preset.supervisor, **found) if found else preset.supervisor
    return prm, variant, bool(found)


def parse_what_if(text: str) -> dict[str, float]:
    """``P_th=0.5,Psi_high=0.7`` -> {field: value}; names are SupervisorParams
    fields (any case) or our GCS names (SW_P_TH...). Raises WhatIfError."""
    gcs = supervisor_param_names()
    fields = {f.name for f in dataclasses.fields(SupervisorParams)}
    out: dict[str, float] = {}
    for part in text.split(","):
        name, sep, raw = part.partition("=")
        name = name.strip()
        if not sep or not name or not raw.strip():
            raise WhatIfError(f"--what-if: {part.strip()!r} is not NAME=VALUE")
        key = gcs.get(name.upper(), name.lower())
        if key not in fields:
            raise WhatIfError(f"--what-if: unknown parameter {name!r}; thresholds: "
                              f"{', '.join(THRESHOLDS)}")  # fmt: skip
        if key not in THRESHOLDS:
            raise WhatIfError(f"--what-if: {name} changes the indices, not the thresholds; "
                              f"replayable: {', '.join(THRESHOLDS)}")  # fmt: skip
        try:
            value = float(raw)
        except ValueError:
            raise WhatIfError(f"--what-if: {name}={raw.strip()!r} is not a number") from None
        spec = spec_of(SupervisorParams, key)
        if not (math.isfinite(value) and spec["min"] <= value <= spec["max"]):
            raise WhatIfError(f"--what-if: {name}={value:g} is out of range "
                              f"[{spec['min']:g}, {spec['max']:g}]")  # fmt: skip
        out[key] = value
    return out


def decide_events(record: FlightRecord, prm: SupervisorParams, variant: Variant) -> list[str]:
    """The event texts a supervisor with ``prm`` and ``variant`` decides on the logged
    indices. A new flight (the flight time going back) resets it, as arming does."""
    from autopilot.supervisor import Supervisor  # the what-if re-runs the autopilot's decision

    preset = get_preset("paper")
    sup = Supervisor(prm, variant, preset.sim.ts_s, preset.vehicle.gravity_m_s2)
    last = math.inf
    out: list[str] = []
    for _t_boot, p, psi, t_flight in record.indices:
        t = round(t_flight, 4)  # float32 on the wire; the step grid is far coarser
        if t < last:
            sup.reset(0.0)
        last = t
        out.extend(event_text(e.kind, e.t, e.p, e.psi, e.law) for e in sup.decide(t, p, psi).events)
    return out


def what_if(record: FlightRecord, changes: dict[str, float]) -> dict[str, Any]:
    """The logged events and those the changed thresholds would have given."""
    if not record.indices:
        raise NotInLogError("--what-if needs the per-step supervisor indices (DEBUG_VECT SUP): "
                          "not in log")  # fmt: skip
    base, variant, from_log = logged_params(record)
    new = dataclasses.replace(base, **changes)  # type: ignore[arg-type]  # float fields only
    ts = get_preset("paper").sim.ts_s
    t = np.array([s[3] for s in record.indices])
    gaps = np.diff(t)
    missing = int(np.sum(np.round(gaps[gaps > 0] / ts) - 1)) if t.size > 1 else 0
    return {
        "missing_steps": missing,
        "logged": {k: getattr(base, k) for k in THRESHOLDS},
        "logged_from": "log" if from_log else "defaults (no PARAM_VALUE SW_* in log)",
        "variant": variant.value,
        "changed": changes,
        "then": list(record.events),
        "same_thresholds": decide_events(record, base, variant),
        "now": decide_events(record, new, variant),
    }


def side_by_side(then: list[str], now: list[str], width: int = 50) -> list[str]:
    """Rows "then | now", equal events on one row, the differences beside blanks."""
    rows = [f"{'then (logged)':<{width}} | now"]
    matcher = difflib.SequenceMatcher(a=then, b=now, autojunk=False)
    for op, a0, a1, b0, b1 in matcher.get_opcodes():
        left, right = then[a0:a1], now[b0:b1]
        for i in range(max(len(left), len(right))):
            lt = left[i] if i < len(left) else ""
            rt = right[i] if i < len(right) else ""
            mark = "|" if op == "equal" else "*"
            rows.append(f"{lt:<{width}} {mark} {rt}")
    return rows


def plot_replay(record: FlightRecord, title: str, path: Path) -> None:
    """The ``sim run --plot`` picture of a logged flight: the track where position and
    reference were streamed, the indices per step (SUP) or at 10 Hz (NAMED_VALUE_FLOAT)."""
    from sim.plot import FlightTraces, draw_flight

    tr = record.track()
    if tr is None:
        raise NotInLogError("--plot needs LOCAL_POSITION_NED and POSITION_TARGET_LOCAL_NED: "
                          "not in log")  # fmt: skip
    if record.indices:
        t, p, psi = (np.array([s[i] for s in record.indices]) for i in (0, 1, 2))
    elif "P" in record.values and "Psi" in record.values:
        pv, sv = np.array(record.values["P"]), np.array(record.values["Psi"])
        n = min(len(pv), len(sv))
        t, p, psi = pv[:n, 0], pv[:n, 1], sv[:n, 1]
    else:
        raise NotInLogError("--plot needs the supervisor indices P and Psi: not in log")
    law = np.zeros_like(t)
    if "law" in record.values:  # 10 Hz: held until the next sample
        lv = np.array(record.values["law"])
        k = np.searchsorted(lv[:, 0], t, side="right") - 1
        law = np.where(k >= 0, lv[np.clip(k, 0, None), 1], 0.0)
    if record.indices:  # the axis in flight time, as the events' t=
        offset = record.indices[0][0] - record.indices[0][3]
        warnings = [float(m.group(1)) for e in record.events if (m := WARNING_T.match(e))]
    else:  # vehicle time from the first sample; the events' flight times do not map onto it
        offset, warnings = float(t[0]) if t.size else 0.0, []
    draw_flight(FlightTraces(
        title=title, x=tr[1], x_ref=tr[2], t=t - offset, p=p, psi=psi, law=law,
        warnings=warnings, prm=logged_params(record)[0]), path)  # fmt: skip


def replay_report(
    record: FlightRecord, file: Path, plot: Path | None, changes: dict[str, float] | None
) -> tuple[dict[str, Any], list[str]]:
    """Everything ``gcs replay`` shows: the JSON object and the text lines."""
    summary = record.summary()
    out: dict[str, Any] = {"file": str(file), **summary}
    lines = [f"replay of {file}: {record.messages} messages"]
    lines += [event_line(e) for e in record.events] or ["no switch events in log"]
    lines += [
        f"duration       {shown(summary['duration_s'], 's', '{:.2f}')}",
        f"items reached  {summary['items_reached']}",
        f"switches       {summary['switches']}",
        f"max altitude   {shown(summary['max_alt_m'], 'm', '{:.2f}')}",
        f"RMSE           {shown(summary['rmse_m'], 'm', '{:.3f}')}",
        f"energy         {shown(summary['energy_kj'], 'kJ', '{:.3f}')}",
    ]
    if changes is not None:
        w = what_if(record, changes)
        out["what_if"] = w
        asked = ", ".join(f"{k}={v:g}" for k, v in changes.items())
        was = ", ".join(f"{k}={w['logged'][k]:g}" for k in changes)
        same = w["same_thresholds"] == w["then"]
        flown = "flown with" if w["logged_from"] == "log" else "default"
        lines.append(f"what-if {asked} ({flown} {was}, rule {w['variant']}); "
                     "open loop: the state as flown")  # fmt: skip
        lines.append("re-deciding with the flown thresholds reproduces the logged events: "
                     + ("yes" if same else "NO"))  # fmt: skip
        if w["missing_steps"]:
            lines.append(f"note: {w['missing_steps']} control steps are missing from the log "
                         "(lost on the link): the re-decision skips them")  # fmt: skip
        lines += ["  " + row for row in side_by_side(w["then"], w["now"])]
        n_then = sum(e.startswith("switch") for e in w["then"])
        n_now = sum(e.startswith("switch") for e in w["now"])
        lines.append(f"switches: then {n_then}, now {n_now}")
    if plot is not None:
        rmse_text, energy = shown(summary["rmse_m"], "m"), shown(summary["energy_kj"], "kJ")
        title = (f"replay of {file.name}\nRMSE {rmse_text}, energy {energy}, "
                 f"{summary['switches']} switches")  # fmt: skip
        plot_replay(record, title, plot)
        out["plot"] = str(plot)
        lines.append(f"plot written to {plot}")
    return out, lines
