"""The parameter protocol as a client, and parameter files QGC and MAVProxy users know.

On the wire (MAVLink parameter protocol, PARAM_ENCODE_BYTEWISE): integer
parameters travel with their bytes in the float field; REAL32 ones as the
float. A PARAM_SET is answered by a PARAM_VALUE: the vehicle's value after
the set, which is the old value if it refused (out of range). Unknown names
get no answer (PX4), so a read that goes unanswered is settled by listing.

Files: QGroundControl's ``.params`` (``#`` comments, then tab-separated
``vehicle-id component-id name value type`` lines, type a MAV_PARAM_TYPE)
is written; that and MAVProxy's ``NAME VALUE`` lines are read.
"""

from __future__ import annotations

import difflib
import struct
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from pymavlink import mavutil

from gcs.link import LinkError, target

__all__ = [
    "Param",
    "ParamFileError",
    "UnknownParam",
    "fetch_all",
    "format_value",
    "read_file",
    "read_param",
    "set_param",
    "write_file",
]

M = mavutil.mavlink
REAL32 = M.MAV_PARAM_TYPE_REAL32
#: MAV_PARAM_TYPE values that carry a whole number bytewise in the float field
INTEGER_TYPES = {M.MAV_PARAM_TYPE_UINT8: "<B", M.MAV_PARAM_TYPE_INT8: "<b",
                 M.MAV_PARAM_TYPE_UINT16: "<H", M.MAV_PARAM_TYPE_INT16: "<h",
                 M.MAV_PARAM_TYPE_UINT32: "<I", M.MAV_PARAM_TYPE_INT32: "<i"}  # fmt: skip
TYPE_NAMES = {v: e.name.removeprefix("MAV_PARAM_TYPE_")
              for v, e in M.enums["MAV_PARAM_TYPE"].items()}  # fmt: skip


class UnknownParam(LookupError):
    """The vehicle has no parameter of that name (a user mistake: exit 2)."""


class ParamFileError(ValueError):
    """A parameter file that cannot be used (message names file and line)."""


@dataclass(frozen=True)
class Param:
    """One parameter as the vehicle reported it: ``value`` decoded (whole numbers
    as floats), ``type`` a MAV_PARAM_TYPE, ``index`` of ``count``."""

    name: str
    value: float
    type: int
    index: int
    count: int

    @property
    def integer(self) -> bool:
        return self.type in INTEGER_TYPES


# -- wire encoding -------------------------------------------------------------
def decode(raw: float, ptype: int) -> float:
    """The value of a PARAM_VALUE's float field (integers unpacked bytewise)."""
    fmt = INTEGER_TYPES.get(ptype)
    if fmt is None:
        return float(raw)
    data = struct.pack("<f", raw)[: struct.calcsize(fmt)]
    return float(struct.unpack(fmt, data)[0])


def encode(value: float, ptype: int) -> float:
    """The float field that carries ``value`` of type ``ptype`` (integers bytewise)."""
    fmt = INTEGER_TYPES.get(ptype)
    if fmt is None:
        return float(np.float32(value))
    data = struct.pack(fmt, int(value)).ljust(4, b"\x00")
    return float(struct.unpack("<f", data)[0])


def format_value(value: float, ptype: int) -> str:
    """Shortest text that reads back as the same value of that type."""
    if ptype in INTEGER_TYPES:
        return str(int(value))
    return np.format_float_positional(np.float32(value), unique=True, trim="-")


def _param(m: Any) -> Param:
    return Param(_name(m.param_id), decode(m.param_value, m.param_type), int(m.param_type),
                 int(m.param_index), int(m.param_count))  # fmt: skip


def _name(raw: Any) -> str:
    if isinstance(raw, bytes):
        raw = raw.decode("ascii", errors="replace")
    return str(raw).split("\x00", 1)[0]


# -- protocol --------------------------------------------------------------------
def fetch_all(
    conn: Any, timeout_s: float, progress: Callable[[int, int], None] | None = None
) -> list[Param]:
    """Every parameter, in index order: PARAM_REQUEST_LIST, then the indices that
    did not come re-requested one by one, until the count is complete or the
    vehicle has been silent for ``timeout_s``."""
    conn.mav.param_request_list_send(*target(conn))
    got: dict[int, Param] = {}
    count: int | None = None
    last_heard = time.monotonic()
    quiet_since = time.monotonic()
    while count is None or len(got) < count:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.2)
        now = time.monotonic()
        if m is not None:
            p = _param(m)
            last_heard = quiet_since = now
            count = p.count
            if 0 <= p.index < p.count and p.index not in got:
                got[p.index] = p
                if progress is not None:
                    progress(len(got), count)
            continue
        if now - last_heard > timeout_s:
            have = f"{len(got)} of {count}" if count is not None else "none"
            raise LinkError(f"parameter list incomplete after {timeout_s:g} s of silence "
                            f"({have} received)")  # fmt: skip
        if now - quiet_since > 0.5:  # the stream has paused: ask for what is missing
            quiet_since = now
            if count is None:
                conn.mav.param_request_list_send(*target(conn))
            else:
                for i in range(count):
                    if i not in got:
                        conn.mav.param_request_read_send(*target(conn), b"", i)
    return [got[i] for i in range(len(got))]


def read_param(conn: Any, name: str, timeout_s: float) -> Param:
    """One parameter by name; :class:`UnknownParam` if the vehicle has none of that name."""
    conn.mav.param_request_read_send(*target(conn), name.encode(), -1)
    p = _await_value(conn, name, min(1.0, timeout_s))
    if p is not None:
        return p
    # unanswered: a lost message, or no such parameter. The full list settles it.
    params = {p.name: p for p in fetch_all(conn, timeout_s)}
    if name in params:
        return params[name]
    close = difflib.get_close_matches(name, list(params), n=3)
    hint = f"; did you mean {', '.join(close)}?" if close else " (gcs param list shows them)"
    raise UnknownParam(f"the vehicle has no parameter {name!r}{hint}")


def _await_value(conn: Any, name: str, timeout_s: float) -> Param | None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.1)
        if m is not None and _name(m.param_id) == name:
            return _param(m)
    return None


def set_param(conn: Any, current: Param, value: float, timeout_s: float) -> Param:
    """Set ``current.name`` to ``value`` (same type) and return what the vehicle
    answered. PARAM_SET is re-sent until a PARAM_VALUE of that name comes; if
    its value is not ``value`` the vehicle refused, and :class:`LinkError` says
    so with the value it kept (and its STATUSTEXT reason, if it gave one)."""
    raw = encode(value, current.type)
    wanted = decode(raw, current.type)
    end = time.monotonic() + timeout_s
    answer = None
    while answer is None and time.monotonic() < end:
        conn.mav.param_set_send(*target(conn), current.name.encode(), raw, current.type)
        answer = _await_value(conn, current.name, min(1.0, end - time.monotonic()))
    if answer is None:
        raise LinkError(f"no answer to setting {current.name} within {timeout_s:g} s")
    if answer.value != wanted:
        reason = _refusal_text(conn, 0.5)
        kept = format_value(answer.value, answer.type)
        raise LinkError(f"the vehicle refused {current.name} = {format_value(wanted, current.type)}"
                        f" and kept {kept}" + (f": {reason}" if reason else ""))  # fmt: skip
    return answer


def _refusal_text(conn: Any, wait_s: float) -> str:
    """A STATUSTEXT that follows a refused set (our vehicle sends one), if any."""
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        m = conn.recv_match(type="STATUSTEXT", blocking=True, timeout=0.1)
        if m is not None and "refused" in m.text:
            return str(m.text).split(":", 1)[-1].strip()
    return ""


def _finite(text: str) -> float:
    """``text`` as a finite number; ValueError saying why it is not one."""
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"{text!r} is not a number") from None
    if not np.isfinite(value):
        raise ValueError(f"{text!r} is not a finite number")
    return value


def parse_value(text: str, p: Param) -> float:
    """``text`` as a value for ``p``; ValueError (a usage error) if it cannot be one."""
    value = _finite(text)
    if p.integer and value != int(value):
        raise ValueError(f"{p.name} is a whole number ({TYPE_NAMES[p.type]}); {text!r} is not")
    return value


# -- files ---------------------------------------------------------------------
def write_file(path: Path, params: list[Param], system: int, component: int) -> None:
    """Write ``params`` as a QGroundControl ``.params`` file."""
    lines = [
        f"# Onboard parameters for Vehicle {system}",
        "#",
        "# Vehicle-Id Component-Id Name Value Type",
    ]
    for p in params:
        lines.append(f"{system}\t{component}\t{p.name}\t{format_value(p.value, p.type)}\t{p.type}")
    path.write_text("\n".join(lines) + "\n")


def read_file(path: Path) -> list[tuple[str, float, int | None, int]]:
    """``(name, value, type or None, line number)`` for every parameter in a QGC
    ``.params`` file or a MAVProxy ``NAME VALUE`` file; :class:`ParamFileError`
    naming the file and line for anything else."""
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamFileError(f"cannot read {path}: {exc}") from None
    out: list[tuple[str, float, int | None, int]] = []
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].strip()
        if not body:
            continue
        fields = body.split("\t") if "\t" in body else body.replace(",", " ").split()
        fields = [f.strip() for f in fields if f.strip()]
        where = f"{path}:{number}"
        if len(fields) == 5:  # QGC: vehicle-id comp-id name value type
            name, value_text, type_text = fields[2], fields[3], fields[4]
            try:
                ptype: int | None = int(type_text)
            except ValueError:
                raise ParamFileError(f"{where}: type {type_text!r} is not a number") from None
            if ptype not in TYPE_NAMES:
                raise ParamFileError(f"{where}: {ptype} is not a MAV_PARAM_TYPE")
        elif len(fields) == 2:  # MAVProxy: NAME VALUE
            name, value_text, ptype = fields[0], fields[1], None
        else:
            raise ParamFileError(f"{where}: expected 'NAME VALUE' or 5 tab-separated fields "
                                 "(vehicle-id comp-id name value type), "
                                 f"got {len(fields)}")  # fmt: skip
        if not 0 < len(name) <= 16:
            raise ParamFileError(f"{where}: {name!r} is not a parameter name (1-16 characters)")
        try:
            value = _finite(value_text)
        except ValueError as exc:
            raise ParamFileError(f"{where}: {exc}") from None
        out.append((name, value, ptype, number))
    if not out:
        raise ParamFileError(f"{path}: no parameters in it")
    return out


def plan_load(
    path: Path, entries: list[tuple[str, float, int | None, int]], vehicle: list[Param]
) -> list[tuple[Param, float]]:
    """The (parameter, new value) pairs a load sets: the file checked against the
    vehicle's list first, so nothing is sent if any line is wrong for it."""
    by_name = {p.name: p for p in vehicle}
    changes: list[tuple[Param, float]] = []
    errors: list[str] = []
    for name, value, ptype, number in entries:
        p = by_name.get(name)
        where = f"{path}:{number}"
        if p is None:
            errors.append(f"{where}: the vehicle has no parameter {name!r}")
        elif ptype is not None and (ptype in INTEGER_TYPES) != p.integer:
            errors.append(f"{where}: {name} is {TYPE_NAMES[p.type]} on the vehicle, "
                          f"{TYPE_NAMES[ptype]} in the file")  # fmt: skip
        elif p.integer and value != int(value):
            errors.append(f"{where}: {name} is a whole number; {value:g} is not")
        elif decode(encode(value, p.type), p.type) != p.value:
            changes.append((p, value))
    if errors:
        more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
        raise ParamFileError(errors[0] + more + "; nothing was sent")
    return changes
