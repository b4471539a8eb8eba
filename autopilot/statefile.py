"""The autopilot's state files (parameters, mission, signing): written whole or not at all,
read without ever ending the process.

``write_json`` writes to a temporary file beside the target and renames it
over (atomic on POSIX), so a crash mid-write leaves the old file. ``read_json``
returns the decoded value, or None with a one-line reason when the file is
absent; a file that cannot be used (unreadable, not UTF-8, not JSON, nested
too deep, NaN or infinite numbers, larger than ``MAX_BYTES``) is renamed
``<name>.corrupt`` (kept for a person to look at, never lost) and read as
absent, so the autopilot starts on its defaults and can fly.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, NamedTuple

__all__ = ["MAX_BYTES", "MAX_DEPTH", "StateRead", "read_json", "reject", "write_json"]

MAX_BYTES = 1 << 20  # 1 MiB: far above any mission or parameter set we write
MAX_DEPTH = 8  # our files nest 3 deep; deeper is not ours (and json recursion is bounded)


class StateRead(NamedTuple):
    """What a state file gave: its value (None: use the defaults) and what to say, if anything."""

    value: Any
    note: str | None


def _depth(text: str) -> int:
    """Deepest bracket nesting of a JSON text (outside strings), without parsing it."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch in "]}":
            depth -= 1
    return deepest


def _refuse_constant(name: str) -> float:
    raise ValueError(f"{name} is not a number JSON allows")


def read_json(path: Path) -> StateRead:
    """The JSON value in ``path``, or None (absent, or set aside as ``.corrupt``)."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        return StateRead(None, None)
    except OSError as exc:
        return StateRead(None, f"{path.name} not read: {exc.strerror or exc}; defaults used")
    try:
        if len(raw) > MAX_BYTES:
            raise ValueError(f"larger than {MAX_BYTES} bytes")
        text = raw.decode("utf-8")
        if _depth(text) > MAX_DEPTH:
            raise ValueError(f"nested deeper than {MAX_DEPTH}")
        value = json.loads(text, parse_constant=_refuse_constant)
    except (UnicodeDecodeError, ValueError, RecursionError) as exc:
        reason = str(exc).splitlines()[0][:120] if str(exc) else type(exc).__name__
        return StateRead(None, _set_aside(path, reason))
    return StateRead(value, None)


def reject(path: Path, reason: str) -> str:
    """Set aside a file that parsed but is not what it should be; the note to say."""
    return _set_aside(path, reason)


def _set_aside(path: Path, reason: str) -> str:
    aside = path.with_name(path.name + ".corrupt")
    try:
        os.replace(path, aside)
        kept = f"kept as {aside.name}"
    except OSError as exc:
        kept = f"could not be set aside: {exc.strerror or exc}"
    return f"{path.name} ignored ({reason}); {kept}; defaults used"


def write_json(path: Path, value: Any) -> None:
    """Write ``value`` as JSON to ``path`` atomically (temporary file, then rename)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(value, indent=1, sort_keys=True, allow_nan=False))
    os.replace(tmp, path)
